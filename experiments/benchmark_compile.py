"""First-update time with a cold and with a warm XLA compilation cache (``derl_rnn.compile_cache``).

For GRU 64 and LTC 16 (rk4 x 6) at L = 1 and L = 8 on InvertedPendulum-v5 (PPO defaults: a
2048-step rollout, 10 x 32 minibatches): one run of a single update with an empty cache folder,
then the same run again with the cache it filled. Prints, per setting, the first rollout (the act
step's compile is in it), the first update (the update's compile), the whole process (TensorFlow's
import included), cold and warm, and the cache's size.

    python experiments/benchmark_compile.py [--policies gru,ltc] [--seq-lens 1,8]
"""

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time

from derl_rnn.compile_cache import with_cache


def one_update(policy: str, seq_len: int, logdir: str, cache: str) -> tuple[float, float, float]:
    """-> (first rollout s, first update s, process s) of a one-update run."""
    flags = ["--policy", policy, "--seq-len", str(seq_len), "--total-steps", "2048", "--logdir", logdir]
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "derl_rnn.run", *flags, "--run-name", "r"],
        env=with_cache(dict(os.environ), cache),
        check=True,
        stderr=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - start
    with open(os.path.join(logdir, "r", "progress.csv")) as f:
        row = next(csv.DictReader(f))
    shutil.rmtree(os.path.join(logdir, "r"))
    return float(row["rollout_s"]), float(row["update_s"]), wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--policies", default="gru,ltc")
    p.add_argument("--seq-lens", default="1,8")
    args = p.parse_args()
    print("policy  L  | first rollout s cold / warm | first update s cold / warm | process s cold / warm | cache MB")
    for policy in args.policies.split(","):
        for seq_len in map(int, args.seq_lens.split(",")):
            with tempfile.TemporaryDirectory() as tmp:
                cache, logdir = os.path.join(tmp, "cache"), os.path.join(tmp, "runs")
                cold, warm = (one_update(policy, seq_len, logdir, cache) for _ in range(2))
                size = sum(os.path.getsize(os.path.join(cache, f)) for f in os.listdir(cache)) / 1e6
            print(
                f"{policy:6} {seq_len:2}  | {cold[0]:6.1f} / {warm[0]:5.1f}              "
                f"| {cold[1]:6.1f} / {warm[1]:5.1f}             | {cold[2]:6.1f} / {warm[2]:5.1f}        | {size:.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
