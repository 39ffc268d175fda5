"""Speed and memory of the continuous-time cells against a Keras GRUCell of the same width.

Ours (LTC with rk4, semi-implicit, euler, adjoint and dopri; the synaptic LTC with ncps's
fused step; CfC; with the full run every ODE cell) and, when the ``ncps`` package is installed
(``pip install -e ".[compare]"``), ncps.keras's LTC (6 unfolds) and CfC, each timed alternately
with the GRU. ``ltc_synaptic`` semi_implicit and ``ncps_ltc`` are the same equations and step.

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

    python experiments/benchmarks/benchmark_cells.py --quick   # GRU, LTCs, CfC (and ncps's if installed), minutes
    python experiments/benchmarks/benchmark_cells.py           # every cell and solver
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time

from derl_rnn.system.quiet import import_tensorflow

BATCH, SEQ, UNITS, N_IN, ENVS = 64, 16, 32, 4, 16


def ncps_cell(kind: str):
    """The Keras cells of the ncps package users know: its LTC (per-synapse, fully connected wiring,
    fused solver, 6 unfolds) and its CfC with our CfC's backbone (one layer as wide as the state)."""
    from ncps.keras import CfCCell, LTCCell
    from ncps.wirings import FullyConnected

    if kind == "ncps_ltc":
        return LTCCell(FullyConnected(UNITS), ode_unfolds=6)
    return CfCCell(UNITS, backbone_units=UNITS, backbone_layers=1, backbone_dropout=0.0)


def build(kind: str, solver: str, grad: str, unfolds: int = 6):
    import keras

    from derl_rnn.cells.make import make_cell

    keras.utils.set_random_seed(0)
    if kind.startswith("ncps"):
        return keras.layers.RNN(ncps_cell(kind))
    options = {} if kind == "cfc" else dict(solver=solver, grad=grad, unfolds=unfolds)  # cfc has no solver
    return keras.layers.RNN(make_cell(kind, UNITS, **options))


def grad_step(layer, *state):
    """Loss gradient of ``layer`` (an RNN over a sequence, or a cell's single step from ``state``)."""
    import tensorflow as tf

    def step(x):
        with tf.GradientTape() as tape:
            out = layer(x, *state)
            loss = tf.reduce_sum(tf.square(out[0] if state else out))
        return tape.gradient(loss, layer.trainable_variables)

    return step


def paired_medians(a: tuple, b: tuple, repeats: int) -> tuple[float, float]:
    """Median ms of calls ``fn(arg)`` for a and b, alternated so that load on a shared machine hits both alike."""
    for fn, arg in (a, b):
        fn(arg)  # trace / compile
        fn(arg)
    times: tuple[list, list] = ([], [])
    for _ in range(repeats):
        for (fn, arg), out in zip((a, b), times):
            start = time.perf_counter()
            result = fn(arg)
            (result[0] if isinstance(result, list) else result).numpy()
            out.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times[0]), 1e3 * statistics.median(times[1])


def benchmarks(kind: str, solver: str, grad: str) -> dict:
    """Name -> (compiled fn, argument), or None where XLA cannot build it."""
    import tensorflow as tf

    rnn = build(kind, solver, grad)
    seq = tf.random.normal((BATCH, SEQ, N_IN))
    rnn(seq)  # build
    cell, zeros = rnn.cell, lambda n: [tf.zeros((n, UNITS))]
    options = getattr(rnn.cell, "options", None)  # only derl_rnn's ODE cells have solver options
    no_xla_grad = options is not None and not options.xla_differentiable  # dopri + bptt
    out = {}
    for jit, tag in ((False, "graph"), (True, "xla")):
        compiled = functools.partial(tf.function, jit_compile=jit)
        out[f"{tag} fwd"] = compiled(rnn), seq
        out[f"{tag} fwd+bwd"] = None if jit and no_xla_grad else (compiled(grad_step(rnn)), seq)
        # the policy's L = 1 update and act: one step of the cell itself, no RNN loop
        out[f"{tag} upd 64x1"] = None if jit and no_xla_grad else (compiled(grad_step(cell, zeros(BATCH))), seq[:, 0])
        out[f"{tag} act 16x1"] = compiled(lambda x: cell(x, zeros(ENVS))[0]), seq[:ENVS, 0]
    return out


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
    parser.add_argument("--quick", action="store_true", help="GRU, LTCs, CfC (and ncps's cells) only, fewer repeats")
    parser.add_argument("--repeats", type=int, default=None, help="timed calls per figure (default 20, quick 7)")
    parser.add_argument(
        "--memory-child", nargs=4, metavar=("KIND", "SOLVER", "GRAD", "UNFOLDS"), help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    import_tensorflow()  # before the functions below load it, so without TensorFlow's C++ start-up lines
    import tensorflow as tf

    tf.get_logger().setLevel("ERROR")  # each configuration traces functions of its own: retracing is the point
    if args.memory_child:
        kind, solver, grad, unfolds = args.memory_child
        return memory_child(kind, solver, grad, int(unfolds))
    repeats = args.repeats or (7 if args.quick else 20)

    configs = [
        ("gru", "rk4", "bptt"),
        ("ltc", "rk4", "bptt"),
        ("ltc", "semi_implicit", "bptt"),
        ("ltc_report", "rk4", "bptt"),
        ("ltc_report", "semi_implicit", "bptt"),
        ("ltc_report", "euler", "bptt"),
        ("ltc_report", "rk4", "adjoint"),
        ("ltc_report", "dopri", "adjoint"),
        ("ltc_synaptic", "semi_implicit", "bptt"),
        ("cfc", "-", "-"),
    ]
    if importlib.util.find_spec("ncps") is not None:  # pip install -e ".[compare]"
        configs += [("ncps_ltc", "fused x6", "bptt"), ("ncps_cfc", "-", "-")]
    if not args.quick:
        # the synaptic LTC's rk4 at 6 unfolds is unstable at 32 units (the state overflows): timed all the same
        configs += [("ltc_report", "dopri", "bptt"), ("ltc_synaptic", "rk4", "bptt")] + [
            (kind, solver, "bptt") for kind in ("ctrnn", "node", "rnnode") for solver in ("euler", "rk4", "dopri")
        ]
    print(
        f"fwd, fwd+bwd: RNN over batch {BATCH} x seq {SEQ}; upd: fwd+bwd of one cell step, batch {BATCH}; "
        f"act: one step, {ENVS} envs. {UNITS} units, {N_IN} inputs, 6 unfolds, dopri rtol=atol=1e-3.\n"
        f"Median of {repeats} calls in ms, (ratio to a GRUCell timed alternately); 'xla' = jit_compile=True."
    )
    gru = benchmarks("gru", "rk4", "bptt")
    print(f"{'cell':12s} {'solver':13s} {'grad':7s}" + "".join(f"{name:>17s}" for name in gru))
    for kind, solver, grad in configs:
        figures = []
        for name, bench in benchmarks(kind, solver, grad).items():
            if bench is None:
                figures.append(f"{'n/a':>17s}")
                continue
            ms, ref = paired_medians(bench, gru[name], repeats)
            figures.append(f"{ms:9.2f} ({ms / ref:4.1f}x)")
        print(f"{kind:12s} {solver:13s} {grad:7s}" + "".join(figures), flush=True)

    print("\npeak extra memory of one gradient step (ltc, rk4), MiB, from the allocator's stats:")
    for grad in ("bptt", "adjoint"):
        mib = {u: measure_memory("ltc", "rk4", grad, u)["bytes"] / 2**20 for u in (6, 24, 96)}
        print(
            f"  {grad:7s} "
            + "  ".join(f"x{u}: {m:7.2f}" for u, m in mib.items())
            + f"   96/6 = {mib[96] / mib[6]:.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
