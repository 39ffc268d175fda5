"""First-update time with a cold and with a warm XLA compilation cache (``derl_rnn.system.compile_cache``).

For GRU 64 and LTC 16 (rk4 x 6) at L = 1 and L = 8 on InvertedPendulum-v5 (PPO defaults: a
2048-step rollout, 10 x 32 minibatches): one run of two updates with an empty cache folder, then
the same run again with the cache it filled. Prints, per setting, the first rollout (the act
step's compile is in it) and the first update (the update's tracing and compile are in it), cold
and warm, beside the second update (no compile: what the first costs without its one-time work),
the whole process (TensorFlow's import included), and the cache's size.

    python experiments/benchmarks/benchmark_compile.py [--policies gru,ltc] [--seq-lens 1,8]
"""

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time

from derl_rnn.system.compile_cache import with_cache


def two_updates(policy: str, seq_len: int, logdir: str, cache: str) -> tuple[float, float, float, float]:
    """-> (first rollout s, first update s, second update s, process s) of a two-update run."""
    flags = ["--policy", policy, "--seq-len", str(seq_len), "--total-steps", "4096", "--logdir", logdir]
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "derl_rnn.run", *flags, "--run-name", "r"],
        env=with_cache(dict(os.environ), cache),
        check=True,
        stderr=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - start
    with open(os.path.join(logdir, "r", "progress.csv")) as f:
        first, second = csv.DictReader(f)
    shutil.rmtree(os.path.join(logdir, "r"))
    return float(first["rollout_s"]), float(first["update_s"]), float(second["update_s"]), wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--policies", default="gru,ltc")
    p.add_argument("--seq-lens", default="1,8")
    args = p.parse_args()
    print("policy L | first rollout s cold / warm | first update s cold / warm | 2nd update s | process s | cache MB")
    for policy in args.policies.split(","):
        for seq_len in map(int, args.seq_lens.split(",")):
            with tempfile.TemporaryDirectory() as tmp:
                cache, logdir = os.path.join(tmp, "cache"), os.path.join(tmp, "runs")
                cold, warm = (two_updates(policy, seq_len, logdir, cache) for _ in range(2))
                size = sum(os.path.getsize(os.path.join(cache, f)) for f in os.listdir(cache)) / 1e6
            print(
                f"{policy:6} {seq_len:2} | {cold[0]:.1f} / {warm[0]:.1f} | {cold[1]:.1f} / {warm[1]:.1f} | "
                f"{cold[2]:.1f} | {cold[3]:.1f} / {warm[3]:.1f} | {size:.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
