"""The main command's first updates, and the reference the tests compare them with.

``python -m derl_rnn.run --alg ppo --policy ltc`` is stopped after ``UPDATES`` updates, as a Ctrl-C
would stop it: its learning-rate schedule is that of the whole 150k-step run, so the rows are the
main command's own. Every column of ``progress.csv`` but the wall-clock ones is compared.

Why ``UPDATES`` and ``RTOL``: on one machine two commits give the curve bit for bit, but AMD EPYC
machines of one kind part already in the first update (a relative 8.5e-8 in ``approx_kl``), and
the gap grows about fivefold an update (5.7e-5 by the fifth) until an episode ends a step earlier
on one machine and the curves part by 3.6e-3 at the sixth. Four updates at 1e-4 hold across CPUs
with a margin of about ten; a change to the arithmetic of a step moves the first update by far more.

Regenerate the reference (never done by the tests; say why in the commit):
    python experiments/reference_curve.py --write
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import signal
import sys
import tempfile

REFERENCE = os.path.join(os.path.dirname(__file__), "..", "tests", "golden", "main_command_curve.csv")
MAIN_COMMAND = ["--alg", "ppo", "--policy", "ltc"]
UPDATES = 4
RTOL, ATOL = 1e-4, 1e-9  # ATOL: columns that are zero in the reference (clip_frac at the first epochs)


def first_updates(run_dir: str, updates: int = UPDATES) -> list[dict[str, str]]:
    """The main command's ``progress.csv`` rows for its first ``updates`` updates, wall-clock columns left out."""
    from derl_rnn.system.quiet import import_tensorflow

    import_tensorflow()  # without its C++ start-up lines
    from derl_rnn.cli import parse_config
    from derl_rnn.run_files.logger import PROGRESS, WALL_CLOCK, read_rows
    from derl_rnn.trainer import Trainer

    trainer = Trainer(parse_config(MAIN_COMMAND)[0], run_dir)
    iterate = trainer.iterate

    def iterate_then_stop():  # the run's own Ctrl-C path: it stops after this update with a checkpoint
        out = iterate()
        if trainer.update == updates:
            os.kill(os.getpid(), signal.SIGINT)
        return out

    trainer.iterate = iterate_then_stop
    handler = signal.signal(signal.SIGINT, signal.default_int_handler)  # a suite may run with SIGINT ignored
    try:
        with contextlib.suppress(KeyboardInterrupt):  # the stop asked for above, should it reach here
            trainer.train()
    finally:
        signal.signal(signal.SIGINT, handler)
    rows = read_rows(os.path.join(run_dir, PROGRESS))
    return [{k: v for k, v in row.items() if k not in WALL_CLOCK} for row in rows]


def read_reference(path: str = REFERENCE) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--write", action="store_true", help=f"rewrite {os.path.normpath(REFERENCE)}")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = first_updates(os.path.join(tmp, "run"))
    if args.write:
        with open(REFERENCE, "w", newline="") as f:
            write_rows(f, rows)
        print(f"wrote {os.path.normpath(REFERENCE)}: {len(rows)} updates")
    else:
        write_rows(sys.stdout, rows)
    return 0


def write_rows(f, rows: list[dict[str, str]]) -> None:
    writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
