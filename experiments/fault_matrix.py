"""Kill-and-resume trials at random moments, second writers and full-disk cases; prints how many kept
the promises.

A kill trial starts a short CartPole run (PPO with mlp, gru and ltc; REINFORCE with gru) in a
subprocess, stops it after a random delay with SIGKILL, SIGTERM or SIGHUP, drawn in turn (so it
lands anywhere: before the folder exists, during the first XLA compile, mid-update, in a checkpoint
write), then does what the README says to do next, with a second random stop during the resume in
every other trial. A second-writer case starts a run and, once its folder exists, a ``--resume`` of
that folder, which must be refused (exit 2) without touching the first run's curve. It passes when the
run ends with exit 0 at its total, its checkpoint loads, every update is in progress.csv and in
TensorBoard exactly once, and no temporary file is left. A disk-full case resumes a finished run
on a tmpfs (root only) with a few bytes to a few kB free: it must fail with one line naming the
file (or finish, when the space sufficed), with the earlier checkpoint intact and no partial file.
An env-fault case trains on ``tests/toy_envs.py``'s Faulty env, which goes wrong at its 105th step
(at its first reset for ``nan-reset``): it must stop with exit 1 and one line naming the env, with
the traceback in ``error.log`` and the checkpoint of the update before intact. A first-minute case
is what a fresh user meets first: an unknown env id refused within 2 s (exit 2, nothing written),
a 2-d action space refused in one line, ``TF_CPP_MIN_LOG_LEVEL`` 1, 2 and 3 without TensorFlow's
start-up lines, ``--wiring autoncp`` without ``--wiring-args``.

    python experiments/fault_matrix.py [--trials 21] [--writers 5] [--seed 0] [--root runs/fault_matrix]
"""

import argparse
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

from derl_rnn.analysis.frozen_policy import load_policy
from derl_rnn.run_files import run_folder
from derl_rnn.run_files.logger import read_rows
from derl_rnn.system.files import TEMP_SUFFIX

TINY = "--env CartPole-v1 --num-envs 2 --steps-per-env 32 --units 8".split()
PPO = "--epochs 2 --minibatches 2".split()
KINDS = {
    "ppo mlp": [*PPO, "--policy", "mlp"],
    "ppo gru": [*PPO, "--policy", "gru"],
    "ppo ltc": [*PPO, "--policy", "ltc", "--solver", "euler", "--unfolds", "2"],
    "reinforce gru": ["--alg", "reinforce", "--policy", "gru", "--steps-per-env", "64"],
}
TOTAL = 1280


STOPS = (signal.SIGKILL, signal.SIGTERM, signal.SIGHUP)
# how a stopped run exits: killed by the signal, or (SIGTERM, SIGHUP caught) 128 + it after its checkpoint
STOPPED = {-s for s in STOPS} | {128 + signal.SIGTERM, 128 + signal.SIGHUP}


def run(args: list[str], kill_after: float | None = None, signum: int = signal.SIGKILL) -> int:
    """``derl_rnn.run ARGS`` -> exit status (one of ``STOPPED`` when stopped by ``signum`` after
    ``kill_after`` seconds)."""
    cmd = [sys.executable, "-m", "derl_rnn.run", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=kill_after)
    except subprocess.TimeoutExpired:
        proc.send_signal(signum)
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:  # a stop that was not honoured: a broken promise, made visible
            proc.kill()
            proc.wait()
            return 999
    return proc.returncode


def go_on(folder: str, fresh: list[str], kill_after: float | None = None, signum: int = signal.SIGKILL) -> int:
    """What the README says to type after a kill: --resume, or the same command if nothing was written."""
    return run(["--resume", folder] if run_folder.is_started(folder) else fresh, kill_after, signum)


def promises_kept(folder: str, total: int = TOTAL) -> list[str]:
    """-> the promises the finished folder breaks (empty: all kept)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    broken = []
    if not run_folder.is_run(folder) or run_folder.saved_step(folder) != total:
        broken.append("not at its total")
    steps = [int(r["step"]) for r in read_rows(os.path.join(folder, "progress.csv"))]
    if not steps or steps[-1] != total or steps != sorted(set(steps)):
        broken.append("curve not continuous")
    tb = [
        e.step
        for e in EventAccumulator(os.path.join(folder, "tb"), size_guidance={"tensors": 0}).Reload().Tensors("update")
    ]
    if tb != steps:
        broken.append("TensorBoard differs from progress.csv")
    if any(name.endswith(TEMP_SUFFIX) for name in os.listdir(folder)):
        broken.append("temporary file left")
    try:
        load_policy(folder)
    except Exception as e:  # noqa: BLE001 - any failure to load is a broken promise, reported
        broken.append(f"checkpoint does not load ({e})")
    return broken


def kill_trial(root: str, i: int, kind: str, rng: np.random.Generator) -> tuple[str, str]:
    folder = os.path.join(root, f"kill-{i}")
    fresh = [*TINY, *KINDS[kind], "--seed", str(i), "--total-steps", str(TOTAL), "--logdir", root]
    fresh += ["--run-name", f"kill-{i}"]
    delays = [rng.uniform(0.5, 15.0)] + ([rng.uniform(0.5, 12.0)] if i % 2 else [])
    signum = STOPS[i % len(STOPS)]
    codes = [run(fresh, delays[0], signum)] + [go_on(folder, fresh, delay, signum) for delay in delays[1:]]
    code = go_on(folder, fresh)  # a finished run resumes as a no-op
    broken = [f"exit {code}"] if code != 0 else promises_kept(folder)
    broken += [f"stopped with exit {c}" for c in codes if c not in STOPPED | {0}]
    landed = [f"{d:.1f} s" + ("" if c in STOPPED else " (ended before it)") for d, c in zip(delays, codes)]
    name = signal.Signals(signum).name
    return f"{kind}, {name} at {', '.join(landed)}", "kept" if not broken else "; ".join(broken)


def second_writer_case(root: str, i: int) -> tuple[str, str]:
    """A run, and once its folder exists a --resume of it: refused, and the run goes on untouched."""
    folder, total = os.path.join(root, f"writer-{i}"), 20 * TOTAL  # long enough to be met while it trains
    fresh = [*TINY, *KINDS["ppo gru"], "--seed", str(i), "--total-steps", str(total), "--logdir", root]
    cmd = [sys.executable, "-m", "derl_rnn.run", *fresh, "--run-name", f"writer-{i}"]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not run_folder.is_started(folder) and first.poll() is None:
        time.sleep(0.05)
    time.sleep(2.0 * i)  # later into the run each time
    second = subprocess.run([sys.executable, "-m", "derl_rnn.run", "--resume", folder], capture_output=True, text=True)
    first.wait()
    ours = [line for line in second.stderr.splitlines() if line.startswith("python -m derl_rnn.run")]
    broken = ([] if first.returncode == 0 else [f"the first run exited {first.returncode}"]) + promises_kept(
        folder, total
    )
    outcome = "kept: refused, exit 2"
    if second.returncode == 0:  # the first had finished: a resume of a finished run does nothing
        outcome = "kept (it ended before the second started)"
    elif not (second.returncode == 2 and len(ours) == 1 and "is in use: process" in ours[0]):
        broken.append(f"the second writer: exit {second.returncode}, {ours}")
    return f"second writer {2.0 * i:.1f} s in", outcome if not broken else "; ".join(broken)


def disk_full_case(root: str, finished: str, leave: int) -> tuple[str, str]:
    disk = os.path.join(root, f"disk-{leave}")
    os.makedirs(disk)
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", disk]).returncode != 0:
        return f"{leave} bytes free", "skipped (cannot mount a tmpfs)"
    try:
        folder = shutil.copytree(finished, os.path.join(disk, "r"))
        with open(os.path.join(disk, "filler"), "wb") as f:
            f.write(b"\0" * max(shutil.disk_usage(disk).free - leave, 0))
        before = run_folder.saved_step(folder)
        out = subprocess.run(
            [sys.executable, "-m", "derl_rnn.run", "--resume", folder, "--total-steps", str(2 * TOTAL)],
            capture_output=True,
            text=True,
        )
        ours = [line for line in out.stderr.splitlines() if line.startswith("python -m derl_rnn.run")]
        broken = []
        if out.returncode not in (0, 1) or (out.returncode == 1 and (len(ours) != 1 or "No space" not in ours[0])):
            broken.append(f"exit {out.returncode}: {ours or out.stderr[-300:]}")
        if run_folder.saved_step(folder) < before or any(n.endswith(TEMP_SUFFIX) for n in os.listdir(folder)):
            broken.append("checkpoint lost or partial file left")
        outcome = "finished" if out.returncode == 0 else ours[0].split(": error: ")[-1][:70] if ours else "?"
        return f"{leave} bytes free", ("kept: " + outcome) if not broken else "; ".join(broken)
    finally:
        subprocess.run(["umount", "-l", disk])


def derl_run(args: list[str], env: dict | None = None) -> tuple[int, list[str], list[str], float]:
    """``derl_rnn.run ARGS`` -> (exit status, our lines, every stderr line, seconds)."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "derl_rnn.run", *args], capture_output=True, text=True, env=env)
    lines = out.stderr.splitlines()
    ours = [line for line in lines if line.startswith("python -m derl_rnn.run")]
    return out.returncode, ours, lines, time.perf_counter() - start


ENV_FAULTS = ("raise", "nan", "shape", "nan-reward", "nan-final", "reward-shape", "nan-reset")


def env_fault_case(root: str, fault: str) -> tuple[str, str]:
    """The env goes wrong in the 4th update (at its first reset for nan-reset): its one line, exit 1."""
    name, at = f"env-{fault}", 0 if fault == "nan-reset" else 105
    env = ["--env", "tests.toy_envs:Faulty-v0", "--env-kwargs", json.dumps({"fault": fault, "at": at})]
    code, ours, _, _ = derl_run(
        [*TINY, *KINDS["ppo gru"], *env, "--total-steps", "512", "--logdir", root, "--run-name", name]
    )
    folder, broken = os.path.join(root, name), []
    if code != 1 or len(ours) != 1 or "env 0 of 2 (tests.toy_envs:Faulty-v0)" not in ours[0]:
        broken.append(f"exit {code}: {ours}")
    log = os.path.join(folder, "error.log")
    if not os.path.isfile(log) or "Traceback" not in open(log).read():
        broken.append("no traceback in error.log")
    saved = run_folder.saved_step(folder) if run_folder.is_run(folder) else None
    if saved != (None if at == 0 else 192) or any(n.endswith(TEMP_SUFFIX) for n in os.listdir(folder)):
        broken.append(f"checkpoint at {saved}, or a partial file left")
    said = ours[0].split(": error: ")[-1].split(" (at step")[0] if ours else "?"
    return f"env fault {fault}", "; ".join(broken) or f"kept: {said}"


# TensorFlow's start-up lines (its import, its devices' probe), which the run hides at any level but 0
START_UP = ("absl::InitializeLog", "oneDNN", "cpu_feature_guard", "cuInit", "cuda")


def first_minute_cases(root: str) -> list[tuple[str, str]]:
    """What a fresh user meets first, each with its promise."""
    rows = []

    def row(name: str, kept: bool, detail: object) -> None:
        rows.append((name, f"{'kept' if kept else 'broken'}: {detail}"))
        print(f"{name}: {rows[-1][1]}", flush=True)

    ids = ["NoSuchEnv-v9"] + (["MiniGrid-MemoryS7-v0"] if importlib.util.find_spec("minigrid") else [])
    for env_id in ids:
        logdir = os.path.join(root, "refused")
        code, ours, lines, seconds = derl_run(["--env", env_id, "--logdir", logdir])
        kept = code == 2 and len(lines) == 1 and len(ours) == 1 and seconds < 2 and not os.path.exists(logdir)
        row(f"--env {env_id}", kept, f"exit {code} in {seconds:.1f} s: {lines}")
    code, _, lines, _ = derl_run(["--env", "tests.toy_envs:CountdownGrid-v0", "--logdir", os.path.join(root, "grid")])
    row("a 2-d MultiDiscrete action space", code == 2 and len(lines) == 1 and "[[2 3] [4 5]]" in lines[0], lines)
    tiny = [*TINY, *KINDS["ppo gru"], "--total-steps", "64", "--logdir", root]
    for level in ("1", "2", "3"):
        code, _, lines, _ = derl_run(
            [*tiny, "--run-name", f"level-{level}"], {**os.environ, "TF_CPP_MIN_LOG_LEVEL": level}
        )
        foreign = [line for line in lines if not line.startswith(("run folder: ", "[ppo gru CartPole-v1]", "done: "))]
        start_up = [line for line in foreign if any(mark in line for mark in START_UP)]
        row(f"TF_CPP_MIN_LOG_LEVEL={level}", code == 0 and not start_up, f"exit {code}, other lines: {foreign}")
    for policy in ("cfc", "ltc"):
        code, _, lines, _ = derl_run(
            [*tiny, "--policy", policy, "--wiring", "autoncp", "--run-name", f"wired-{policy}"]
        )
        args = run_folder.read_config(os.path.join(root, f"wired-{policy}")).wiring_args if code == 0 else {}
        said = [line for line in lines if not line.startswith(("[", "run folder: ", "done: "))]
        kept = code == 0 and args == {"output_size": 2} and bool(said) and said[0].startswith("--wiring autoncp: ")
        row(f"--policy {policy} --wiring autoncp", kept, f"exit {code}, {said}")
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, default=21)  # 7 of each stop signal
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--root", default="runs/fault_matrix")
    p.add_argument("--writers", type=int, default=5, help="second-writer cases")
    args = p.parse_args()
    shutil.rmtree(args.root, ignore_errors=True)
    os.makedirs(args.root)
    rng, kinds, rows = np.random.default_rng(args.seed), list(KINDS), []
    start = time.time()
    for i in range(args.trials):
        rows.append(kill_trial(args.root, i, kinds[i % len(kinds)], rng))
        print(f"[{i + 1}/{args.trials}, {time.time() - start:.0f} s] {rows[-1][0]}: {rows[-1][1]}", flush=True)
    for i in range(args.writers):
        rows.append(second_writer_case(args.root, i))
        print(f"{rows[-1][0]}: {rows[-1][1]}", flush=True)
    finished = os.path.join(args.root, "kill-1")
    for leave in (0, 512, 4096, 12_000, 40_000) if os.path.isdir(finished) else ():
        rows.append(disk_full_case(args.root, finished, leave))
        print(f"disk full, {rows[-1][0]}: {rows[-1][1]}", flush=True)
    others = []
    for fault in ENV_FAULTS:
        others.append(env_fault_case(args.root, fault))
        print(f"{others[-1][0]}: {others[-1][1]}", flush=True)
    others += first_minute_cases(args.root)
    kept = sum(r[1].startswith("kept") for r in rows[: args.trials])
    landed = sum("ended before" not in r[0] for r in rows[: args.trials])
    writers = sum(r[1].startswith("kept") for r in rows[args.trials : args.trials + args.writers])
    print(f"\nkill and resume: {kept} of {args.trials} kept every promise ({landed} with every stop mid-run)")
    print(f"second writers: {writers} of {args.writers} kept every promise")
    clean = sum(r[1].startswith("kept") for r in others)
    print(f"env faults and the first minute: {clean} of {len(others)} kept every promise")
    return 0 if kept == args.trials and writers == args.writers and clean == len(others) else 1


if __name__ == "__main__":
    sys.exit(main())
