"""Memory on the cart-pole: velocities hidden (``--mask-obs 2,3``), the LTC and the report's LTC vs GRU vs MLP.

The policy sees only x and alpha; balancing needs the velocities, so a policy has to
estimate them from what it has seen. The recurrent policies (the LTC with its GRU critic, the
report's LTC, the GRU, 16 units)
train with truncated BPTT over sequences of 8 steps (``--seq-len 8``: memory needs
gradients through time), the MLP (2x64, memoryless) with single steps, all with the
same budget and the report's PPO settings and reward. The report could not solve a
masked task with LTC cells. Writes ``ROOT/episode_length.png``, ``ROOT/failures.csv``
(failure protocol on each final policy, on the masked env) and ``ROOT/summary.csv`` (per policy:
steps to 950 and final mean length per seed, and their IQM across seeds with 95% bootstrap
intervals, with the ``stats`` extra).

    python experiments/masked_cartpole.py [--quick | --tiny] [--workers N] [--seeds N] [--policies 'GRU 16,MLP 2x64']
"""

import os
import sys

from derl_rnn.analysis.curves import plot_curves
from derl_rnn.studies import experiment

POLICIES = {  # kind, units, L
    "LTC 16": ("ltc", 16, 8),
    "report's LTC 16": ("ltc_report", 16, 8),
    "GRU 16": ("gru", 16, 8),
    "MLP 2x64": ("mlp", 64, 1),
}


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__)
    p.add_argument("--policies", type=experiment.names(POLICIES), default=list(POLICIES), help="labels to train")
    args = p.parse_args(argv)
    root = experiment.root(args, __file__)
    steps = experiment.pick(args, full=400_000, quick=20_000, tiny=256)
    seeds = range(experiment.pick(args, args.seeds, 1, 1))
    runs, eval_steps = experiment.pick(args, (20, 128), (20, 128), (2, 128))
    specs = {
        label: [
            experiment.cartpole_run(args, f"{kind}{units}-s{s}", kind, units, steps, s, mask_obs="2,3", seq_len=seq_len)
            for s in seeds
        ]
        for label, (kind, units, seq_len) in POLICIES.items()
        if label in args.policies
    }
    groups = experiment.train_groups(args, root, specs)
    print(
        plot_curves(
            groups,
            os.path.join(root, "episode_length.png"),
            threshold=experiment.CONVERGED_LENGTH,
            title="InvertedPendulum-v5, velocities masked: episode length",
        )
    )
    rows = [
        (label, os.path.basename(d), r.total, round(r.mean_return, 1))
        for label, dirs in groups.items()
        for d, r in zip(dirs, experiment.evaluate_runs(dirs, runs, eval_steps))
    ]
    experiment.write_table(
        os.path.join(root, "failures.csv"),
        ("policy", "run", f"failures in {runs} x {eval_steps} steps", "mean return per run"),
        rows,
    )
    summary = []
    for label, dirs in groups.items():
        if dirs:
            reached, finals = experiment.seed_results(dirs)
            per_seed = (
                " ".join("-" if r is None else str(int(r)) for r in reached),
                " ".join(f"{f:.0f}" for f in finals),
            )
            summary.append((label, *per_seed, *experiment.iqm_cells(args, reached, finals, steps)))
    experiment.write_table(
        os.path.join(root, "summary.csv"),
        ("policy", "steps to 950 per seed", "final mean length per seed", *experiment.IQM_COLUMNS),
        summary,
    )
    experiment.stats_note()
    return 0 if any(groups.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
