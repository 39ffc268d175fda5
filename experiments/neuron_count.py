"""Report fig. 13: failures of trained LTC policies against their neuron count.

LTC policies with 5, 6, 7, 8, 16 and 32 neurons, several seeds each, trained with the
report's PPO settings on the cart-pole (as in cartpole_ltc_ppo.py), then each put
through the failure protocol: 20 runs of 128 steps with different seeds, every fall
counted, reset and continued, deterministic actions. The report's finding: fewer
failures with more neurons, 5 the smallest count that solves it (one 5-neuron policy
had none). Writes ``ROOT/failures.png`` (one point per trained policy) and
``ROOT/failures.csv``.

    python experiments/neuron_count.py [--quick | --tiny] [--workers N] [--seeds N]
"""

import os
import sys

import numpy as np
from matplotlib.figure import Figure

from derl_rnn.analysis.figures import save_figure
from derl_rnn.studies import experiment


def plot_failures(points: list[tuple[int, int]], path: str, runs: int, steps: int) -> str:
    """Scatter of (neuron count, total failures), jittered sideways so equal points stay visible."""
    counts = sorted({n for n, _ in points})
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.add_subplot()
    jitter = np.random.default_rng(0).uniform(-0.15, 0.15, len(points))
    ax.scatter([counts.index(n) + j for (n, _), j in zip(points, jitter)], [f for _, f in points], s=30, alpha=0.8)
    ax.set_xticks(range(len(counts)), [str(n) for n in counts])
    ax.set(
        xlabel="neurons",
        ylabel=f"failures in {runs} runs x {steps} steps",
        title="LTC policies on the cart-pole: failures vs neuron count",
    )
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__)
    args = p.parse_args(argv)
    root = experiment.root(args, __file__)
    steps = experiment.pick(args, full=400_000, quick=20_000, tiny=256)
    counts = experiment.pick(args, full=(5, 6, 7, 8, 16, 32), quick=(5, 8, 32), tiny=(5, 6))
    seeds = range(experiment.pick(args, args.seeds, 1, 1))
    runs, eval_steps = experiment.pick(args, (20, 128), (20, 128), (2, 128))
    specs = {n: [experiment.cartpole_run(args, f"ltc{n}-s{s}", "ltc", n, steps, s) for s in seeds] for n in counts}
    groups = experiment.train_groups(args, root, specs)
    rows = [
        (n, os.path.basename(d), r.total, round(r.mean_return, 1))
        for n, dirs in groups.items()
        for d, r in zip(dirs, experiment.evaluate_runs(dirs, runs, eval_steps))
    ]
    experiment.write_table(
        os.path.join(root, "failures.csv"), ("neurons", "run", "failures", "mean return per run"), sorted(rows)
    )
    if rows:
        print(plot_failures([(n, f) for n, _, f, _ in rows], os.path.join(root, "failures.png"), runs, eval_steps))
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
