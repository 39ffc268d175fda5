"""Time to solve the cart-pole in a warm session: ``derl_rnn.train`` called again in one Python
process, as a researcher in a notebook calls it, after a first call of the same settings.

One process imports derl_rnn, solves a ``SETTING`` of ``time_to_solve.py`` once with a seed of its
own (the first call, which compiles), then once per seed ``0 .. --seeds - 1``: each of these is a
later call, reusing the first's compiled programs (``derl_rnn.trainers.warm``). A thread watches the run's
``progress.csv`` and, at its first row whose mean episode length reaches 950, notes the seconds
since the call and stops the run as Ctrl-C does. Writes ``ROOT/session-SETTING.csv`` (per call: the
seed, seconds from the call, training seconds, env steps; the first call's seed is ``--seeds``).

    python experiments/benchmarks/warm_session.py ltc-fast [--seeds 5] [--root runs/time_to_solve]
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import signal
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # its sibling, when imported by the tests too
from time_to_solve import SETTINGS, Solve, first_solved  # noqa: E402

import derl_rnn  # noqa: E402
from derl_rnn.cli import Parser, parse_config, positive_int  # noqa: E402
from derl_rnn.studies.experiment import write_table  # noqa: E402


def solve_once(flags: list[str], seed: int, root: str, name: str, limit_s: float, poll_s: float = 0.02) -> Solve:
    """One ``derl_rnn.train`` call of ``flags`` with ``seed``, stopped at its first solved row."""
    cfg = dataclasses.replace(parse_config(flags)[0], seed=seed, logdir=root, run_name=name)
    progress = os.path.join(root, name, "progress.csv")
    found: list[Solve] = []
    done = threading.Event()
    start = time.perf_counter()

    def watch() -> None:
        while not done.is_set():
            row = first_solved(progress)
            if row is not None or time.perf_counter() - start > limit_s:
                if row is not None:
                    found.append(Solve(time.perf_counter() - start, float(row["time"]), int(float(row["step"]))))
                os.kill(os.getpid(), signal.SIGINT)  # the run stops after its update, as on Ctrl-C
                return
            time.sleep(poll_s)

    shutil.rmtree(os.path.join(root, name), ignore_errors=True)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    # the watcher's stop ends the call; one that lands after the run's end cuts the join short
    with contextlib.suppress(KeyboardInterrupt):
        try:
            derl_rnn.train(cfg)
        finally:
            done.set()
            watcher.join()
    return found[0] if found else Solve(None, None, None)


def main(argv: list[str] | None = None) -> int:
    p = Parser(doc=__doc__)
    p.add_argument("setting", choices=sorted(SETTINGS), help="what to time (time_to_solve.py's settings)")
    p.add_argument("--seeds", type=positive_int, default=5, help="later calls, one per seed")
    p.add_argument("--limit", type=positive_int, default=900, help="seconds a call may take to solve")
    p.add_argument("--root", default=os.path.join("runs", "time_to_solve"), help="folder of the runs and table")
    args = p.parse_args(argv)
    os.makedirs(args.root, exist_ok=True)
    rows = []
    for seed in [args.seeds, *range(args.seeds)]:  # the first call, then the timed later ones
        name = f"{args.setting}-s{seed}-session"
        solve = solve_once(SETTINGS[args.setting], seed, args.root, name, args.limit)
        said = "not solved" if solve.seconds is None else f"solved in {solve.seconds:.1f} s ({solve.steps:,} steps)"
        print(f"{name}{' (first call)' if seed == args.seeds else ''}: {said}", flush=True)
        rows.append((seed, solve.seconds, solve.training_s, solve.steps))
    header = ("seed", "seconds", "training_s", "steps")
    write_table(os.path.join(args.root, f"session-{args.setting}.csv"), header, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
