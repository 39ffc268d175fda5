"""``python -m derl_rnn.evaluate RUN_DIR``: the report's failure-rate protocol on a saved policy.

Loads the policy with its normalisation statistics, runs ``--runs`` simulations of
``--steps`` env steps with seeds ``--seed, --seed + 1, ...`` (every termination is a
failure: counted, reset, continued) and prints failures per run, in total, the
mean return per run, and the number and mean return of the episodes that ended (the
measure where an episode ends at its goal, as on POPGym and MiniGrid). ``--render DIR``
also writes frames and a GIF of one run where MuJoCo can render offscreen. Bad input: one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys


def build_parser() -> argparse.ArgumentParser:
    from derl_rnn.analysis.failures import RUNS, STEPS
    from derl_rnn.cli import Parser, positive_int  # its errors are one line, exit status 2

    p = Parser(
        prog="python -m derl_rnn.evaluate",
        doc=__doc__,
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (config.json + checkpoint.npz)")
    p.add_argument("--runs", type=positive_int, default=RUNS, help="simulations, one seed each")
    p.add_argument("--steps", type=positive_int, default=STEPS, help="env steps per simulation")
    p.add_argument("--seed", type=int, default=0, help="seed of the first simulation")
    p.add_argument("--sample", action="store_true", help="sample actions instead of the mean / argmax")
    p.add_argument(
        "--step", type=positive_int, default=None, help="evaluate the checkpoint kept at this step (--keep-checkpoints)"
    )
    p.add_argument("--render", metavar="DIR", default="", help="write frames and episode.gif of one run here")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.render:
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless; read when mujoco is first imported
    prog = "python -m derl_rnn.evaluate"
    from derl_rnn.run_files.run_folder import require_run  # no TensorFlow yet: a bad folder fails fast
    from derl_rnn.system.quiet import import_tensorflow

    try:
        require_run(args.run_dir)
    except ValueError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    import_tensorflow()
    from derl_rnn.analysis.agent import Agent
    from derl_rnn.analysis.failures import failure_rate
    from derl_rnn.analysis.render import RenderError, render_episode

    try:
        agent = Agent.load(args.run_dir, deterministic=not args.sample, seed=args.seed, step=args.step)
        agent.make_env().close()  # the policy loads without its env; an env that is missing or changed is one line
    except (ValueError, OSError, KeyError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    print(
        f"{args.run_dir}{'' if args.step is None else f' at step {args.step:,}'}: "
        f"{agent.cfg.policy} {agent.cfg.units} units on {agent.cfg.env}, "
        f"{'sampled' if args.sample else 'deterministic'} actions"
    )
    print("\n".join(failure_rate(agent, args.runs, args.steps, args.seed).lines()))
    if args.render:
        try:
            paths = render_episode(agent, args.render, args.steps, args.seed)
            print(f"rendered {len(paths) - 1} frames and {paths[-1]}")
        except RenderError as e:
            print(f"render skipped: {e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
