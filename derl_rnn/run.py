"""Command line: ``python -m derl_rnn.run --alg ppo --policy ltc``.

Every flag is a field of the ``--alg``'s config class in ``derl_rnn.config``;
``--help`` shows each with its default for the ``--alg`` and ``--policy`` given.
The resolved config is written to ``RUN_DIR/config.json``.
"""

from __future__ import annotations

import os
import signal
import sys
import traceback

from derl_rnn.cli import parse_config
from derl_rnn.envs.ids import check_env_id
from derl_rnn.system.quiet import import_tensorflow
from derl_rnn.system.stop_signals import die_with_parent

PROG = "python -m derl_rnn.run"
ERROR_LOG = "error.log"  # RUN_DIR/error.log: the traceback of the env's exception that stopped the run


def where_to_go_on(trainer) -> str:
    """What the user types next, from what the run folder holds now."""
    from derl_rnn.run_files.run_folder import is_started

    again = f"{PROG} --resume {trainer.run_dir}"
    if not is_started(trainer.run_dir):
        return "nothing was written; run the same command again"
    if trainer.saved_env_steps is None:
        return f"it has no checkpoint yet; start it over with: {again}"
    return f"its checkpoint at step {trainer.saved_env_steps:,} is intact; continue with: {again}"


def finished(trainer) -> str:
    """The run's last line: where it is and what the user types next."""
    run_dir, more = trainer.run_dir, 2 * trainer.cfg.total_steps
    return (
        f"done: {trainer.env_steps:,} steps in {run_dir}; next: python -m derl_rnn.evaluate {run_dir} | "
        f"python -m derl_rnn.export {run_dir} OUT_DIR | tensorboard --logdir {os.path.dirname(run_dir) or '.'} | "
        f"{PROG} --resume {run_dir} --total-steps {more}"
    )


def main(argv: list[str] | None = None) -> int:
    cfg, _, resume = parse_config(sys.argv[1:] if argv is None else argv, PROG)
    try:
        check_env_id(cfg.env)  # before TensorFlow's import, seconds long
    except ValueError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    die_with_parent()
    import_tensorflow()
    from derl_rnn.envs.backends.base import EnvError
    from derl_rnn.run_files.run_folder import Busy, new_run_dir
    from derl_rnn.trainers import trainer_class

    try:
        run_dir = resume or new_run_dir(cfg)
        # builds envs and policy and reads the checkpoint: bad input and corrupt files fail here, before any write
        trainer = trainer_class(cfg)(cfg, run_dir, resume=bool(resume))
    except (ValueError, Busy) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    if resume and not trainer.resumed:
        print(f"{run_dir} never reached a checkpoint: starting it over", file=sys.stderr)
    try:
        trainer.train()
        print(finished(trainer), file=sys.stderr)
    except Busy as e:  # another run took the folder since the Trainer looked
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        signum = trainer.stop_signal or signal.SIGINT
        print(f"\n{PROG}: interrupted at step {trainer.env_steps:,}; {where_to_go_on(trainer)}", file=sys.stderr)
        return 128 + signum
    except EnvError as e:
        log = os.path.join(run_dir, ERROR_LOG)
        with open(log, "w") as f:
            traceback.print_exception(e, file=f)
        step = trainer.env_steps if e.step is None else e.step
        print(f"{PROG}: error: {e} (at step {step:,}; traceback in {log}); {where_to_go_on(trainer)}", file=sys.stderr)
        return 1
    except FloatingPointError as e:
        where = f"policy {cfg.policy}, solver {cfg.ode.solver}, step {trainer.env_steps:,}"
        print(f"{PROG}: error: {e} ({where}); {where_to_go_on(trainer)}", file=sys.stderr)
        return 1
    except OSError as e:  # a full disk, a folder that vanished or became unwritable
        print(f"{PROG}: error: {e}; {where_to_go_on(trainer)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
