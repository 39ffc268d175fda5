"""Env steps per second: MuJoCo's own step, raw vector env, rollout with the policy, training.

"mujoco/s" is the limit: the same model's ``MjData`` for every env stepped in C by
``mujoco.rollout`` on one thread, with random controls held for the env's frame skip, and no
Python around it (no observations, rewards or resets); every other rate is given against it
too. Each row's raw rate is its simulator stepped with random actions: gymnasium's
``SyncVectorEnv``, or EnvPool's backend for the ``envpool`` rows. The rollout and training
rates of that (policy, envs, ``--vec-envs`` entry) are measured right after it, so the ratios
rollout/raw and training/raw are what to compare across machines. "own/s" is the raw rate
of the row's backend (``envs.vec_env``: ``serial`` skips the vector env's info dicts and copies).
"bound/mj" is the most training/mj could be with this update: the
training rate if the rollout cost MuJoCo's own time and nothing more, 1 / (1 + update s x mujoco/s
/ 2048); a synchronous PPO at these settings cannot pass it. "train/slower" is the training rate
against the rate the slower side alone allows, 2048 / max(rollout s, update s): what ``--extra
"--overlap true"`` (the two at once) can at most reach, 1.0. Each figure is the median
over ``--repeats`` timings, after a first update whose time (mostly compiling) is printed on
its own.

    python experiments/benchmarks/benchmark_throughput.py                 # MLP and GRU, 1/8/16 envs
    python experiments/benchmarks/benchmark_throughput.py --policies ltc --envs 16
    python experiments/benchmarks/benchmark_throughput.py --envs 8,16 --vec-envs serial,mujoco
    python experiments/benchmarks/benchmark_throughput.py --policies gru,ltc --envs 16 --extra "--seq-len 8"
    python experiments/benchmarks/benchmark_throughput.py --steppers-only --envs 1,16,64 --env InvertedDoublePendulum-v5
    python experiments/benchmarks/benchmark_throughput.py --steppers-only --envs 8,16 --env tests.toy_envs:SlowStep-v0 \
        --steppers serial,async
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time

import numpy as np

from derl_rnn.system.quiet import import_tensorflow

import_tensorflow()  # before the imports below load it, so without TensorFlow's C++ start-up lines
from mujoco_limit import median_rate, mujoco_rate  # noqa: E402  (beside this script)

from derl_rnn.cli import parse_config  # noqa: E402
from derl_rnn.envs.make import sync_vec_env  # noqa: E402
from derl_rnn.envs.spec import EnvSpec  # noqa: E402
from derl_rnn.envs.vec_env import make_backend  # noqa: E402
from derl_rnn.trainers import trainer_class  # noqa: E402

ROLLOUT = 2048  # env steps per rollout, as the default PPO settings


def raw_rate(env: str, num_envs: int, repeats: int, stepper: str = "gymnasium") -> float:
    """Random actions straight into gymnasium's SyncVectorEnv ("gymnasium") or a backend (a
    ``--vec-env`` value)."""
    spec = EnvSpec(env, vec_env=stepper)
    envs = sync_vec_env(spec, num_envs) if stepper == "gymnasium" else make_backend(spec, num_envs)
    envs.reset(seed=0)
    actions = [np.stack([envs.single_action_space.sample() for _ in range(num_envs)]) for _ in range(64)]
    steps_per_env = ROLLOUT // num_envs

    def raw():
        for i in range(steps_per_env):
            envs.step(actions[i % 64])

    rate = median_rate(raw, steps_per_env * num_envs, repeats)
    envs.close()
    return rate


def measure(policy: str, num_envs: int, vec_env: str, env: str, repeats: int, extra: list[str]) -> dict[str, float]:
    """Rollout and training rates with the envs stepped by ``vec_env``."""
    steps_per_env = ROLLOUT // num_envs  # same 2048-step rollout as the default PPO settings
    total = ["--total-steps", str(steps_per_env * num_envs * 1000)]  # a multiple of the envs, any size of them
    flags = ["--policy", policy, "--num-envs", str(num_envs), "--vec-env", vec_env, "--env", env, *total, *extra]
    cfg = dataclasses.replace(parse_config(flags)[0], steps_per_env=steps_per_env)
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = trainer_class(cfg)(cfg, run_dir)  # --extra '--overlap true': the overlapped loop
        runner = trainer.runner
        runner.reset(seed=0)

        learning = []  # per training iteration: the update and the save (with --overlap, beside the rollout)

        def train():
            metrics, _ = trainer.iterate()
            start = time.perf_counter()
            trainer.save()
            learning.append(metrics["update_s"] + time.perf_counter() - start)

        t = time.perf_counter()
        train()  # compiles everything: the first update's time is mostly XLA's
        first = time.perf_counter() - t
        rollout = lambda: runner.collect(steps_per_env)
        n = steps_per_env * num_envs
        out = {
            "rollout": median_rate(rollout, n, repeats),
            "train": median_rate(train, n, repeats),
            "first": first,
        }
        out["rollout_s"] = n / out["rollout"]
        out["update_s"] = statistics.median(learning[1:])  # without the first, compiling one
        trainer.envs.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--policies", default="mlp,gru")
    p.add_argument("--envs", default="1,8,16", help="vector env sizes")
    p.add_argument("--vec-envs", default="serial", help="--vec-env values: serial, async, envpool, mujoco")
    p.add_argument("--env", default="InvertedPendulum-v5")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--extra", default="", help="more derl_rnn.run flags, e.g. '--solver euler'")
    p.add_argument("--steppers-only", action="store_true", help="only the envs' rates, each stepper against MuJoCo")
    p.add_argument(
        "--steppers", default="gymnasium,serial,mujoco", help="with --steppers-only: gymnasium and --vec-env values"
    )
    a = p.parse_args()
    if a.steppers_only:
        steppers = a.steppers.split(",")
        print(f"{'env':28}{'envs':>5}{'mujoco/s':>10}" + "".join(f"{s + '/s':>13}" for s in steppers))
        for n in map(int, a.envs.split(",")):
            rates = [mujoco_rate(a.env, n, a.repeats), *(raw_rate(a.env, n, a.repeats, s) for s in steppers)]
            print(f"{a.env:28}{n:>5}{rates[0]:>10,.0f}" + "".join(f"{r:>13,.0f}" for r in rates[1:]), flush=True)
        return
    print(
        f"{'policy':8}{'envs':>5}{'vec env':>8}{'mujoco/s':>10}{'raw/s':>10}{'own/s':>10}{'rollout/s':>11}"
        f"{'train/s':>10}{'raw/mj':>8}{'rollout/mj':>11}{'train/mj':>10}{'rollout/raw':>13}{'train/raw':>11}"
        f"{'first update s':>16}{'rollout s':>11}{'update s':>10}{'bound/mj':>10}{'train/slower':>14}"
    )
    for policy in a.policies.split(","):
        for n in map(int, a.envs.split(",")):
            for vec_env in a.vec_envs.split(","):
                mj = mujoco_rate(a.env, n, a.repeats)
                raw = raw_rate(a.env, n, a.repeats, "envpool" if vec_env == "envpool" else "gymnasium")
                own = raw_rate(a.env, n, a.repeats, vec_env)
                r = measure(policy, n, vec_env, a.env, a.repeats, a.extra.split())
                print(
                    f"{policy:8}{n:>5}{vec_env:>8}{mj:>10,.0f}{raw:>10,.0f}{own:>10,.0f}{r['rollout']:>11,.0f}"
                    f"{r['train']:>10,.0f}{raw / mj:>8.2f}{r['rollout'] / mj:>11.2f}{r['train'] / mj:>10.2f}"
                    f"{r['rollout'] / raw:>13.2f}{r['train'] / raw:>11.2f}{r['first']:>16.1f}"
                    f"{r['rollout_s']:>11.3f}{r['update_s']:>10.3f}{1 / (1 + r['update_s'] * mj / ROLLOUT):>10.2f}"
                    f"{r['train'] * max(r['rollout_s'], r['update_s']) / ROLLOUT:>14.2f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
