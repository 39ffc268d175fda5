"""Command line: ``python -m derl_rnn.run --alg ppo --policy ltc``.

Every flag is a field of the ``--alg``'s config class in ``derl_rnn.config``;
``--help`` shows each with its default for the ``--alg`` and ``--policy`` given.
The resolved config is written to ``RUN_DIR/config.json``.
"""

from __future__ import annotations

import dataclasses
import sys

from derl_rnn.cli import parse_config

PROG = "python -m derl_rnn.run"


def resumed_config(run_dir: str, given: set[str], total_steps: int):
    """The saved config of ``run_dir``, with the new total when ``--total-steps`` was given."""
    from derl_rnn import checkpoint

    if not checkpoint.is_run(run_dir):
        raise ValueError(f"--resume {run_dir!r} is not a run folder (it needs config.json and checkpoint.npz)")
    changed = given - {"resume", "total_steps", "alg"}
    if changed:
        raise ValueError(
            f"--{sorted(changed)[0].replace('_', '-')} cannot change when resuming; only --total-steps can"
        )
    saved = checkpoint.read_config(run_dir)
    return dataclasses.replace(saved, total_steps=total_steps) if "total_steps" in given else saved


def main(argv: list[str] | None = None) -> int:
    cfg, given, resume = parse_config(sys.argv[1:] if argv is None else argv, PROG)
    from derl_rnn.trainer import Trainer, new_run_dir

    try:
        if resume:
            cfg, run_dir = resumed_config(resume, given, cfg.total_steps), resume
        else:
            run_dir = new_run_dir(cfg)
        trainer = Trainer(cfg, run_dir)  # builds envs and policy: bad input fails here, before any file
    except ValueError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    try:
        trainer.train(resume=bool(resume))
    except FloatingPointError as e:
        print(
            f"{PROG}: error: {e} (policy {cfg.policy}, solver {cfg.ode.solver}, step {trainer.step})", file=sys.stderr
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
