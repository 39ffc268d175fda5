"""Where a rollout's vector step goes: the envs, the runner's Python around them, and the act step.

The rollout is one compiled TensorFlow loop whose env step is a ``numpy_function`` back into
Python, so neither cProfile nor TensorFlow's profiler splits it. Here timers wrap the runner's
``_env_step`` (the Python half of each vector step) and the backend's ``step``; what is
left of the loop's time is the act step and the loop's own TensorFlow (the ``numpy_function``
round trip, the budget and reset ops). Medians over ``--repeats`` rollouts, after a first one
that compiles. Then that last part alone: the act step in a compiled loop of its own (with XLA,
as the runner's, without, and without its sampling), and a loop of empty ``numpy_function`` calls.

    python experiments/benchmarks/rollout_split.py --policy ltc --num-envs 16
    python experiments/benchmarks/rollout_split.py --policy gru --num-envs 8 --extra "--vec-env serial"
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

from derl_rnn.system.quiet import import_tensorflow

import_tensorflow()  # before the imports below load it, so without TensorFlow's C++ start-up lines
import tensorflow as tf  # noqa: E402

from derl_rnn.cli import parse_config  # noqa: E402
from derl_rnn.trainer import Trainer  # noqa: E402

PARTS = ("envs", "runner python", "act + loop")
LOOP = 500  # iterations of the loops that time the act step and the round trip alone


def timed(fn: Callable, totals: dict[str, float], key: str) -> Callable:
    def wrapper(*args):
        start = time.perf_counter()
        try:
            return fn(*args)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


def split(trainer: Trainer, repeats: int) -> dict[str, float]:
    """ms per vector step of each of ``PARTS`` and of the whole loop, for ``trainer``'s runner (whose
    methods it wraps in timers)."""
    cfg, runner = trainer.cfg, trainer.runner
    totals = dict.fromkeys(("envs", "env_step", "loop"), 0.0)
    backend = runner.envs.backend  # the envs' own step, below the pipeline's reward, mask and checks
    backend.step = timed(backend.step, totals, "envs")
    runner._env_step = timed(runner._env_step, totals, "env_step")
    loop = runner._compile_loop()  # traced again: the loop calls the _env_step it was traced with
    runner.loop = timed(loop, totals, "loop")
    runner.reset(seed=cfg.seed)
    runner.collect(cfg.steps_per_env)  # compiles
    rows = []
    for _ in range(repeats):
        totals.update(dict.fromkeys(totals, 0.0))
        runner.collect(cfg.steps_per_env)
        envs, env_step, whole = totals["envs"], totals["env_step"], totals["loop"]
        rows.append((envs, env_step - envs, whole - env_step, whole))
    per_step = 1e3 / cfg.steps_per_env
    return {k: statistics.median(r[i] for r in rows) * per_step for i, k in enumerate((*PARTS, "vector step"))}


def in_a_loop(step: Callable, start: tuple, repeats: int) -> float:
    """ms per iteration of ``tf.while_loop`` over ``step`` (loop vars -> loop vars), compiled once."""
    loop = tf.function(
        lambda *x: tf.while_loop(lambda i, *_: i < LOOP, lambda i, *x: (i + 1, *step(*x)), (0, *x)), autograph=False
    )
    loop(*start)
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        loop(*start)
        times.append(time.perf_counter() - begin)
    return statistics.median(times) / LOOP * 1e3


def act_alone(trainer: Trainer, repeats: int) -> dict[str, float]:
    """ms per act step of ``trainer``'s policy in a loop with no envs (its observation moved each
    step, so that nothing folds away): sampled with XLA as the runner's and without, and its
    deterministic mode with XLA; and per empty ``numpy_function`` call of the batch."""
    policy, n = trainer.policy, trainer.cfg.num_envs
    obs = tf.random.normal((n, policy.obs_dim))
    state = tf.zeros((n, policy.state_size))
    out = {}
    generator = tf.random.Generator.from_seed(0)  # named: the act step holds its variable weakly
    for deterministic, jit in ((False, True), (False, False), (True, True)):
        act = policy.make_act(generator, deterministic=deterministic, jit=jit)

        def step(o: tf.Tensor, s: tf.Tensor, act=act) -> tuple[tf.Tensor, tf.Tensor]:
            return o + 1e-3, act(o, s)[3]

        name = f"act{', its mode' if deterministic else ''}, jit {str(jit).lower()}"
        out[name] = in_a_loop(step, (obs, state), repeats)

    def round_trip(o: tf.Tensor) -> tuple[tf.Tensor]:
        return (tf.ensure_shape(tf.numpy_function(lambda x: x, [o], tf.float32), o.shape),)

    out["empty numpy_function"] = in_a_loop(round_trip, (obs,), repeats)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="ltc")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--env", default="InvertedPendulum-v5")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--extra", default="", help="more flags of `python -m derl_rnn.run`")
    args = p.parse_args(argv)
    steps = max(1, 2048 // args.num_envs)  # a rollout of the default 2,048 env steps
    flags = ["--policy", args.policy, "--env", args.env, "--num-envs", str(args.num_envs)]
    flags += ["--steps-per-env", str(steps), *args.extra.split()]
    # kept to the end: it holds the generator its runner's act step samples with
    trainer = Trainer(parse_config(flags)[0], "/nonexistent")
    ms = split(trainer, args.repeats)
    print(f"{args.policy}, {args.num_envs} envs, {args.env}: ms per vector step (median of {args.repeats} rollouts)")
    for key, value in ms.items():
        print(f"  {key:<22} {value:7.3f}")
    print(f"the last part alone, ms per iteration of a loop of {LOOP} (median of {args.repeats}):")
    for key, value in act_alone(trainer, args.repeats).items():
        print(f"  {key:<22} {value:7.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
