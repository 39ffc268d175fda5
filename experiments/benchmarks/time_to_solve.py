"""Time to solve the cart-pole as a user feels it: process wall time from the command to the first
mean episode length >= 950, with a cold and a warm XLA cache, and in a warm session
(``derl_rnn.train`` called again in one process: ``warm_session.py``), beside SB3's peers.

Each run is ``python -m derl_rnn.run SETTING --seed S`` started by this script, which watches its
``progress.csv`` and stops it at the first row whose ``episode_length`` (the mean of the last 20 ended
episodes) reaches 950. "cold" gives the run an empty XLA cache folder (``derl_rnn/system/compile_cache.py``),
"warm" the folder its cold run filled, so the two runs of a seed compute the same numbers and differ
only in what they compile. Runs go one at a time, cold then warm for each seed, so that they share
the machine with nothing of each other.

With ``--peers PYTHON`` (a venv's python with sb3-contrib, which pulls in stable-baselines3 and
torch: ``experiments/benchmarks/peer_time_to_solve.py`` says how to make it) the same watcher times SB3's PPO
and sb3-contrib's RecurrentPPO (settings ``sb3-ppo``, ``sb3-recurrent-ppo``) at rl-zoo's tuned
InvertedPendulum settings, through a script that writes the same ``progress.csv``.

Writes ``ROOT/time_to_solve.csv``: per setting and cache, the seeds solved, the median seconds to
solve with its range, the median seconds of training alone and env steps, and each seed's seconds.

    python experiments/benchmarks/time_to_solve.py [--settings ltc-fast,sb3-ppo] [--seeds 5] [--peers PYTHON]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import subprocess
import sys
import time

import numpy as np

from derl_rnn.cli import Parser, positive_int
from derl_rnn.run_files.logger import read_rows
from derl_rnn.studies.experiment import CONVERGED_LENGTH, names, write_table
from derl_rnn.system.compile_cache import with_cache

REPORT = ["--preset", "cartpole-report", "--total-steps", "400000"]  # fig. 14's protocol
# label -> the flags of python -m derl_rnn.run after it (the fast presets do not anneal their learning
# rate, so a longer budget than their own changes nothing before it ends)
SETTINGS: dict[str, list[str]] = {
    "ltc-fast": ["--preset", "cartpole-ltc-fast", "--total-steps", "60000"],
    "mlp-fast": ["--preset", "cartpole-mlp-fast", "--total-steps", "60000"],
    "main": ["--alg", "ppo", "--policy", "ltc"],  # the README's main command: LTC 16 (GRU critic), defaults
    "main-overlap": ["--alg", "ppo", "--policy", "ltc", "--overlap", "true"],  # the same, update beside rollout
    "main-mlp": ["--alg", "ppo", "--policy", "mlp"],  # the main command's settings with the MLP 2x64
    "mlp-report": [*REPORT, "--policy", "mlp"],
    "gru-report": [*REPORT, "--policy", "gru"],
    "ltc-report": [*REPORT, "--policy", "ltc_report", "--units", "16"],
}
# in this order: the cold run fills the folder that the warm run reads; "session" is the later calls of
# derl_rnn.train in one process (warm_session.py), a column of its own beside "from the command"
CACHES = ("cold", "warm", "session")
PEERS = ("sb3-ppo", "sb3-recurrent-ppo")  # peer_time_to_solve.py --algo, beside this script


@dataclasses.dataclass(frozen=True)
class Solve:
    """One run's time to solve; ``seconds`` is None when it ended or hit the limit unsolved."""

    seconds: float | None
    training_s: float | None  # the progress row's own clock: from the run's first step
    steps: int | None


def first_solved(progress: str) -> dict[str, str] | None:
    """The first row of ``progress`` whose mean episode length reaches 950, if any."""
    rows = read_rows(progress) if os.path.isfile(progress) else []
    return next((r for r in rows if float(r["episode_length"] or "nan") >= CONVERGED_LENGTH), None)


def watch(command: list[str], run_dir: str, env: dict[str, str], limit_s: float, poll_s: float = 0.05) -> Solve:
    """Start ``command`` (which writes ``run_dir/progress.csv``) and stop it at its first solved row."""
    start = time.perf_counter()
    with open(run_dir + ".log", "w") as log:
        proc = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            while True:
                ended = proc.poll() is not None  # read after the poll: an ended run's last row counts
                row = first_solved(os.path.join(run_dir, "progress.csv"))
                seconds = time.perf_counter() - start
                if row is not None:
                    return Solve(seconds, float(row["time"]), int(float(row["step"])))
                if ended or seconds > limit_s:
                    return Solve(None, None, None)
                time.sleep(poll_s)
        finally:
            proc.kill()
            proc.wait()


def derl_command(setting: str, seed: int, logdir: str, name: str) -> list[str]:
    flags = [*SETTINGS[setting], "--seed", str(seed), "--logdir", logdir, "--run-name", name]
    return [sys.executable, "-m", "derl_rnn.run", *flags]


def peer_command(python: str, algo: str, seed: int, run_dir: str) -> list[str]:
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peer_time_to_solve.py")
    return [python, script, "--algo", algo, "--seed", str(seed), "--run-dir", run_dir]


def in_one_session(setting: str, seeds: int, root: str, limit_s: float, peers: str = "") -> list[Solve]:
    """``warm_session.py``'s later calls of ``setting`` in one process, one per seed (a peer's:
    ``peer_time_to_solve.py --session``, which stops a run at its budget, not at ``limit_s``)."""
    here = os.path.dirname(os.path.abspath(__file__))
    if setting in PEERS:
        command = [peers, os.path.join(here, "peer_time_to_solve.py"), "--algo", setting, "--session", str(seeds)]
        command += ["--root", root]
    else:
        command = [sys.executable, os.path.join(here, "warm_session.py"), setting, "--seeds", str(seeds)]
        command += ["--root", root, "--limit", str(limit_s)]
    subprocess.run(command, env=_own_env(), check=True)
    table = read_rows(os.path.join(root, f"session-{setting}.csv"))
    cell = lambda r, k, kind: kind(float(r[k])) if r[k] else None  # noqa: E731
    later = [r for r in table if int(r["seed"]) < seeds]  # not the first call, which compiles
    return [Solve(cell(r, "seconds", float), cell(r, "training_s", float), cell(r, "steps", int)) for r in later]


def summary(label: str, cache: str, solves: list[Solve]) -> tuple:
    hit = [s for s in solves if s.seconds is not None]
    seconds = [s.seconds for s in hit]
    median = (lambda xs: f"{np.median(xs):.1f}") if hit else (lambda xs: None)
    return (
        label,
        cache,
        f"{len(hit)}/{len(solves)}",
        median(seconds),
        f"{min(seconds):.1f}-{max(seconds):.1f}" if hit else None,
        median([s.training_s for s in hit]),
        int(np.median([s.steps for s in hit])) if hit else None,
        " ".join("-" if s.seconds is None else f"{s.seconds:.1f}" for s in solves),
    )


def main(argv: list[str] | None = None) -> int:
    p = Parser(doc=__doc__)
    p.add_argument("--settings", type=names([*SETTINGS, *PEERS]), help="what to time ('' = all; peers with --peers)")
    p.add_argument("--seeds", type=positive_int, default=5, help="seeds per setting (and cache)")
    p.add_argument("--peers", default="", help="python of a venv with sb3-contrib, for SB3's peers")
    p.add_argument("--caches", type=names(CACHES), default=list(CACHES), help="cold, warm (from the command), session")
    p.add_argument("--limit", type=positive_int, default=900, help="seconds a run may take to solve")
    p.add_argument("--root", default=os.path.join("runs", "time_to_solve"), help="folder of the runs and table")
    p.checks.append(_peers_given)
    p.checks.append(_cold_before_warm)
    args = p.parse_args(argv)
    settings = args.settings or [*SETTINGS, *(PEERS if args.peers else ())]
    os.makedirs(args.root, exist_ok=True)
    rows = []
    for setting in settings:
        caches = [c for c in CACHES if c in args.caches]
        if setting in PEERS:  # no XLA cache: "-" is from the command
            caches = [*(["-"] if {"cold", "warm"} & set(caches) else []), *(["session"] if "session" in caches else [])]
        solves: dict[str, list[Solve]] = {cache: [] for cache in caches}
        if "session" in solves:
            solves["session"] = in_one_session(setting, args.seeds, args.root, args.limit, args.peers)
        for seed in range(args.seeds):
            cache_dir = os.path.join(args.root, "xla_cache", f"{setting}-s{seed}")
            shutil.rmtree(cache_dir, ignore_errors=True)
            for cache in [c for c in caches if c != "session"]:
                name = f"{setting}-s{seed}" + ("" if cache == "-" else f"-{cache}")
                run_dir = os.path.join(args.root, name)
                shutil.rmtree(run_dir, ignore_errors=True)
                if setting in PEERS:
                    command, env = peer_command(args.peers, setting, seed, run_dir), _own_env()
                else:
                    command, env = derl_command(setting, seed, args.root, name), with_cache(_own_env(), cache_dir)
                solve = watch(command, run_dir, env, args.limit)
                print(f"{name}: {_said(solve)}", flush=True)
                solves[cache].append(solve)
        rows += [summary(setting, cache, s) for cache, s in solves.items()]
    header = ("setting", "cache", "solved", "median s", "range s", "median training s", "median steps", "s per seed")
    write_table(os.path.join(args.root, "time_to_solve.csv"), header, rows)
    return 0


def _peers_given(args: argparse.Namespace) -> str | None:
    if args.peers and not os.access(args.peers, os.X_OK):
        return f"--peers {args.peers!r} is not an executable python"
    peers = [s for s in args.settings or () if s in PEERS]
    if peers and not args.peers:
        return f"--settings {peers[0]} needs --peers PYTHON, a venv's python with sb3-contrib"
    return None


def _cold_before_warm(args: argparse.Namespace) -> str | None:
    if "warm" in args.caches and "cold" not in args.caches:
        return "--caches warm needs cold, whose run fills the cache that the warm run reads"
    return None


def _own_env() -> dict[str, str]:
    """This process's environment without an XLA cache of the user's, so that cold means cold."""
    env = dict(os.environ)
    env.pop("TF_XLA_FLAGS", None)
    return env


def _said(solve: Solve) -> str:
    if solve.seconds is None:
        return "not solved"
    return f"solved in {solve.seconds:.1f} s ({solve.training_s:.1f} s training, {solve.steps:,} steps)"


if __name__ == "__main__":
    sys.exit(main())
