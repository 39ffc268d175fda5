"""Per-call latency of an exported policy's ``step`` at batch 1, for every policy kind.

Each kind is built with the PPO defaults (untrained: the latency does not depend on the weights),
saved as a run, exported with ``derl_rnn.export`` and reloaded with ``tf.saved_model.load``; then
``step(obs, state)`` is called with its state fed back, as in a control loop, and so is the
``step`` signature (a concrete function: less Python dispatch). Beside them, the same decision
through the package's own ``Agent.act`` and, where onnxruntime and tf2onnx are installed, through
ONNX Runtime. Each figure is the median (and 90th percentile) over ``--calls`` calls after
``--warmup`` calls, in microseconds.

    taskset -c 0 python experiments/benchmarks/benchmark_export.py
    python experiments/benchmarks/benchmark_export.py --policies gru,ltc --calls 500
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import tempfile
import time
from collections.abc import Callable

import numpy as np

from derl_rnn.cells.registry import policy_kinds
from derl_rnn.cli import parse_config
from derl_rnn.export import ONNX_FILE, export
from derl_rnn.run_files.run_folder import write_config
from derl_rnn.trainer import Trainer


def latency(call: Callable[[], None], calls: int, warmup: int) -> tuple[float, float]:
    """(median, 90th percentile) of one call, in microseconds."""
    for _ in range(warmup):
        call()
    times = np.empty(calls)
    for i in range(calls):
        t = time.perf_counter()
        call()
        times[i] = time.perf_counter() - t
    return tuple(np.percentile(times, [50, 90]) * 1e6)


def measure(kind: str, calls: int, warmup: int, onnx: bool) -> tuple[int, dict[str, tuple[float, float]]]:
    """-> (the exported state's size, latency by way of calling)."""
    import tensorflow as tf

    from derl_rnn.analysis.agent import Agent

    with tempfile.TemporaryDirectory() as root:
        run_dir, out_dir = os.path.join(root, "run"), os.path.join(root, "export")
        trainer = Trainer(parse_config(["--policy", kind, "--num-envs", "1"])[0], run_dir)
        os.makedirs(run_dir)
        write_config(trainer.cfg, run_dir)
        trainer.save()
        export(run_dir, out_dir, onnx=onnx)
        model, agent = tf.saved_model.load(out_dir), Agent.load(run_dir)
        obs = np.zeros((1, agent.policy.obs_dim), agent.make_env().observation_space.dtype)  # as the export takes it
        state = [model.initial_state(1)]
        signature = model.signatures["step"]

        def step():
            state[0] = model.step(obs, state[0])[1]

        def signature_step():
            state[0] = signature(obs=obs, state=state[0])["next_state"]

        out = {
            "step": latency(step, calls, warmup),
            "signatures['step']": latency(signature_step, calls, warmup),
            "Agent.act": latency(lambda: agent.act(obs[0]), calls, warmup),
        }
        if onnx:
            import onnxruntime as ort

            session = ort.InferenceSession(os.path.join(out_dir, ONNX_FILE), providers=["CPUExecutionProvider"])
            feed = {"obs": obs, "state": model.initial_state(1).numpy()}

            def onnx_step():
                feed["state"] = session.run(["next_state"], feed)[0]

            out["ONNX Runtime"] = latency(onnx_step, calls, warmup)
        return model.initial_state(1).shape[1], out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--policies", default=",".join(policy_kinds()), help="comma-separated policy kinds")
    p.add_argument("--calls", type=int, default=2000, help="timed calls per figure")
    p.add_argument("--warmup", type=int, default=200, help="untimed calls first")
    args = p.parse_args()
    onnx = all(importlib.util.find_spec(m) for m in ("tf2onnx", "onnxruntime"))
    columns = ["step", "signatures['step']", "Agent.act"] + (["ONNX Runtime"] if onnx else [])
    print(f"| policy | state size | {' | '.join(f'{c}, median (p90) us' for c in columns)} |")
    print("| --- " * (len(columns) + 2) + "|", flush=True)
    for kind in args.policies.split(","):
        size, r = measure(kind, args.calls, args.warmup, onnx)
        figures = " | ".join(f"{r[c][0]:.0f} ({r[c][1]:.0f})" for c in columns)
        print(f"| {kind} | {size} | {figures} |", flush=True)


if __name__ == "__main__":
    main()
