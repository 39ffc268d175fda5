"""Speed and memory of the continuous-time cells against a Keras GRUCell of the same width.

Time: forward and forward+backward of keras.layers.RNN(cell) on a PPO-like
minibatch (batch 64, sequence 16, 32 units, 4 inputs) in tf.function, with and
without jit_compile, and a policy-like ``act`` step (16 envs, one step, forward).
Medians over ``--repeats`` calls, and each figure's ratio to the GRU's.

Memory: the peak bytes one gradient step allocates beyond what was live before
it, for unfolds 6, 24 and 96 under bptt and adjoint. CPU memory stats exist only
with TensorFlow's BFC allocator for the CPU (TF_CPU_ALLOCATOR_USE_BFC=true, set
before TF starts), so each configuration runs in a subprocess with it on and
reads tf.config.experimental.get_memory_info('CPU:0'); on a GPU the same call
reads the GPU allocator. Process RSS would drown the figures in the ~0.5 GB
runtime and tracemalloc does not see TF's allocations.

    python experiments/benchmark_cells.py --quick   # GRU and LTC only, about 2 minutes on 2 cores
    python experiments/benchmark_cells.py           # every cell and solver
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

BATCH, SEQ, UNITS, N_IN, ENVS = 64, 16, 32, 4, 16


def build(kind: str, solver: str, grad: str, unfolds: int = 6):
    import keras

    from derl_rnn.cells import make_cell

    keras.utils.set_random_seed(0)
    return keras.layers.RNN(make_cell(kind, UNITS, solver=solver, grad=grad, unfolds=unfolds))


def grad_step(rnn):
    import tensorflow as tf

    def step(seq):
        with tf.GradientTape() as tape:
            loss = tf.reduce_sum(tf.square(rnn(seq)))
        return tape.gradient(loss, rnn.trainable_variables)

    return step


def median_ms(fn, arg, repeats: int) -> float:
    fn(arg)  # trace / compile
    fn(arg)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn(arg)
        (out[0] if isinstance(out, list) else out).numpy()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def time_config(kind: str, solver: str, grad: str, repeats: int) -> dict:
    import tensorflow as tf

    rnn = build(kind, solver, grad)
    seq = tf.random.normal((BATCH, SEQ, N_IN))
    obs, state = tf.random.normal((ENVS, N_IN)), [tf.zeros((ENVS, UNITS))]
    rnn(seq)  # build
    row = {}
    for jit in (False, True):
        tag = "xla" if jit else "graph"
        row[f"fwd {tag}"] = median_ms(tf.function(rnn, jit_compile=jit), seq, repeats)
        # what a policy's act does: one step of the cell itself, no RNN loop
        row[f"act {tag}"] = median_ms(tf.function(lambda x: rnn.cell(x, state)[0], jit_compile=jit), obs, repeats)
        if jit and (solver, grad) == ("dopri", "bptt"):
            row[f"fwd+bwd {tag}"] = float("nan")  # XLA cannot compile TFP's unbounded loop's gradient
        else:
            row[f"fwd+bwd {tag}"] = median_ms(tf.function(grad_step(rnn), jit_compile=jit), seq, repeats)
    return row


def memory_child(kind: str, solver: str, grad: str, unfolds: int) -> None:
    """Runs in a subprocess with the BFC CPU allocator: prints the step's peak extra bytes as JSON."""
    import tensorflow as tf

    device = "GPU:0" if tf.config.list_physical_devices("GPU") else "CPU:0"
    rnn = build(kind, solver, grad, unfolds)
    seq = tf.random.normal((BATCH, SEQ, N_IN))
    step = tf.function(grad_step(rnn))
    step(seq)[0].numpy()
    tf.config.experimental.reset_memory_stats(device)
    before = tf.config.experimental.get_memory_info(device)["current"]
    step(seq)[0].numpy()
    peak = tf.config.experimental.get_memory_info(device)["peak"]
    print(json.dumps({"bytes": peak - before, "device": device}))


def measure_memory(kind: str, solver: str, grad: str, unfolds: int) -> dict:
    env = {**os.environ, "TF_CPU_ALLOCATOR_USE_BFC": "true", "TF_CPP_MIN_LOG_LEVEL": "3"}
    cmd = [sys.executable, __file__, "--memory-child", kind, solver, grad, str(unfolds)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="GRU and LTC only, fewer repeats")
    parser.add_argument("--repeats", type=int, default=None, help="timed calls per figure (default 20, quick 7)")
    parser.add_argument("--memory-child", nargs=4, metavar=("KIND", "SOLVER", "GRAD", "UNFOLDS"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_child:
        kind, solver, grad, unfolds = args.memory_child
        return memory_child(kind, solver, grad, int(unfolds))
    repeats = args.repeats or (7 if args.quick else 20)

    configs = [("gru", "-", "-"), ("ltc", "rk4", "bptt"), ("ltc", "semi_implicit", "bptt"),
               ("ltc", "euler", "bptt"), ("ltc", "rk4", "adjoint"), ("ltc", "dopri", "adjoint")]
    if not args.quick:
        configs += [("ltc", "dopri", "bptt")] + [
            (kind, solver, "bptt") for kind in ("ctrnn", "node", "rnnode") for solver in ("euler", "rk4", "dopri")]
    print(f"batch {BATCH} x seq {SEQ}, {UNITS} units, {N_IN} inputs; act = {ENVS} envs x 1 step; "
          f"6 unfolds; dopri rtol=atol=1e-3; median of {repeats} calls, ms (ratio to gru)")
    rows = {}
    for kind, solver, grad in configs:
        rows[(kind, solver, grad)] = time_config(kind, "rk4" if kind == "gru" else solver,
                                                 "bptt" if kind == "gru" else grad, repeats)
        ref, row = rows[configs[0]], rows[(kind, solver, grad)]
        cells = "  ".join(f"{name} {row[name]:7.2f} ({row[name] / ref[name]:4.1f}x)" for name in row)
        print(f"{kind:7s} {solver:13s} {grad:7s}  {cells}", flush=True)

    print("\npeak extra memory of one gradient step (ltc, rk4), MiB, from the allocator's stats:")
    for grad in ("bptt", "adjoint"):
        mib = {u: measure_memory("ltc", "rk4", grad, u)["bytes"] / 2**20 for u in (6, 24, 96)}
        print(f"  {grad:7s} " + "  ".join(f"x{u}: {m:7.2f}" for u, m in mib.items())
              + f"   96/6 = {mib[96] / mib[6]:.2f}", flush=True)


if __name__ == "__main__":
    main()
