"""How training's cost grows with the work: env steps/s, rollout and update time, peak memory.

One setting is changed at a time from PPO + GRU 64 on InvertedPendulum-v5 with 16 envs x 128
steps (2048 per update): the number of envs (the rollout kept at 2048 steps), the width, the
sequence length L, the rollout size, and for the LTC 16 its solver's unfolds. Each setting
trains in a fresh process (so its peak RSS is its own): a first update to compile, then the
median of ``--repeats`` updates, each a rollout, an update and a checkpoint; then, in the same
process, MuJoCo's own step rate for the same model and number of envs (``mujoco_limit``), the
limit the steps/s are given against.

    python experiments/benchmarks/benchmark_scaling.py                  # every sweep, about 10 minutes
    python experiments/benchmarks/benchmark_scaling.py --sweeps envs,units --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time

BASE = ["--policy", "gru", "--units", "64", "--num-envs", "16", "--steps-per-env", "128", "--total-steps", "131072"]
SWEEPS: dict[str, list[tuple[str, list[str]]]] = {
    "envs": [
        (f"{n} envs x {2048 // n}", ["--num-envs", str(n), "--steps-per-env", str(2048 // n)]) for n in (1, 4, 16, 64)
    ],
    "units": [(f"GRU {u}", ["--units", str(u)]) for u in (16, 64, 256)],
    "seq_len": [(f"L = {n}", ["--seq-len", str(n)]) for n in (1, 8, 32)],
    "rollout": [(f"{16 * n} steps per update", ["--steps-per-env", str(n)]) for n in (32, 128, 512)],
    "unfolds": [
        (f"LTC 16, rk4 x{u}", ["--policy", "ltc_report", "--units", "16", "--unfolds", str(u)]) for u in (1, 6, 24)
    ],
}


def measure(flags: list[str], repeats: int) -> dict[str, float]:
    """Runs in the child process: -> steps/s, seconds of rollout and of update, first update, peak RSS."""
    import resource

    from derl_rnn.system.quiet import import_tensorflow

    import_tensorflow()
    from mujoco_limit import mujoco_rate

    from derl_rnn.cli import parse_config
    from derl_rnn.trainer import Trainer

    cfg = parse_config([*BASE, *flags])[0]
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = Trainer(cfg, run_dir)
        trainer.runner.reset(seed=0)
        start = time.perf_counter()
        trainer.iterate()
        first = time.perf_counter() - start
        times, rollout, update = [], [], []
        for _ in range(repeats):
            start = time.perf_counter()
            metrics, _ = trainer.iterate()
            trainer.save()
            times.append(time.perf_counter() - start)
            rollout.append(metrics["rollout_s"])
            update.append(metrics["update_s"])
        trainer.envs.close()
    steps = cfg.num_envs * cfg.steps_per_env
    return {
        "steps_per_s": steps / statistics.median(times),
        "mujoco_per_s": mujoco_rate(cfg.env, cfg.num_envs, repeats),
        "rollout_s": statistics.median(rollout),
        "update_s": statistics.median(update),
        "first_s": first,
        "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sweeps", default=",".join(SWEEPS), help=f"comma-separated, from {', '.join(SWEEPS)}")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--child", default="", help=argparse.SUPPRESS)  # one setting's flags, as JSON
    a = p.parse_args()
    if a.child:
        print(json.dumps(measure(json.loads(a.child), a.repeats)))
        return
    unknown = set(a.sweeps.split(",")) - set(SWEEPS)
    if unknown:
        p.error(f"--sweeps {', '.join(sorted(unknown))} unknown; choose from {', '.join(SWEEPS)}")
    columns = [("mujoco/s", 10), ("steps/s", 9), ("/mujoco", 9), ("rollout s", 11), ("update s", 10)]
    columns += [("first s", 9), ("peak RSS MiB", 14)]
    print(f"{'sweep':9}{'setting':26}" + "".join(f"{name:>{width}}" for name, width in columns))
    for sweep in a.sweeps.split(","):
        for label, flags in SWEEPS[sweep]:
            child = [sys.executable, __file__, "--child", json.dumps(flags), "--repeats", str(a.repeats)]
            done = subprocess.run(child, capture_output=True, text=True)
            if done.returncode:
                sys.exit(f"{label} failed:\n{done.stderr[-2000:]}")
            r = json.loads(done.stdout.splitlines()[-1])
            print(
                f"{sweep:9}{label:26}{r['mujoco_per_s']:>10,.0f}{r['steps_per_s']:>9,.0f}"
                f"{r['steps_per_s'] / r['mujoco_per_s']:>9.2f}{r['rollout_s']:>11.3f}{r['update_s']:>10.3f}"
                f"{r['first_s']:>9.1f}{r['rss_mib']:>14,.0f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
