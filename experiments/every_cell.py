"""Every policy kind on the cart-pole and on the cart-pole with its velocities masked, several seeds.

``InvertedPendulum-v5`` with the report's reward, PPO with derl_rnn's defaults for each
kind (MLP 2x64 and GRU/LSTM 64 at lr 3e-4; the ODE cells 16 units at lr 1e-3, rk4 x6 with BPTT): once with the full
observation (the recurrent kinds see single steps, L = 1) and once with the velocities
hidden (``--mask-obs 2,3``; the recurrent kinds train on sequences of L = 8, the MLP on
single steps as the memoryless reference). Writes ``ROOT/cartpole.png`` and
``ROOT/masked.png`` (episode length against env steps, mean and range over seeds) and
``ROOT/every_cell.csv``: per task and kind, seeds that reached a mean length of 950,
env steps to it per seed, best and final mean length, failures of the final policies in
the report's protocol (20 x 128 steps), end-to-end env steps/s, and the IQM across seeds of
the steps to 950 and of the final length with 95% bootstrap intervals; and ``ROOT/profile.png``,
the kinds' performance profiles over both tasks (final mean length / 1000; both need the
``stats`` extra).

    python experiments/every_cell.py [--quick | --tiny] [--workers N] [--seeds N] [--kinds ltc,gru] [--tasks masked]
"""

import argparse
import os
import sys

import numpy as np

from derl_rnn.analysis import stats
from derl_rnn.analysis.curves import plot_curves, read_curve
from derl_rnn.cells.registry import policy_kinds
from derl_rnn.studies import experiment

TASKS = {"cartpole": dict(), "masked": dict(mask_obs="2,3")}


def steps_per_s(run_dir: str) -> float:
    """End to end, compiling included: the last logged rate since the run began."""
    x, rate = read_curve(run_dir, "steps_per_s")
    return float(rate[-1])


def summary_row(
    args: argparse.Namespace, task: str, kind: str, dirs: list[str], failures: list[int], budget: int
) -> tuple:
    cells, reached, finals = experiment.seed_cells(dirs)
    return (
        task,
        kind,
        *cells,
        " / ".join(str(f) for f in failures),
        f"{np.median([steps_per_s(d) for d in dirs]):.0f}",
        *experiment.iqm_cells(args, reached, finals, budget),
    )


def plot_profile(
    args: argparse.Namespace, groups: dict[tuple[str, str], list[str]], tasks: list[str], kinds: list[str], path: str
) -> str:
    """Performance profiles of the final mean length / 1000, the tasks as strata (the seeds each kind
    finished on every task)."""
    scores = {}
    for kind in kinds:
        finals = [experiment.seed_results(groups[(task, kind)])[1] for task in tasks]
        runs = min(len(f) for f in finals)
        if runs:
            scores[kind] = np.array([f[:runs] for f in finals]).T / 1000
    reps = experiment.pick(args, stats.REPS, stats.REPS, 100)
    return stats.plot_performance_profile(
        scores,
        np.linspace(0, 1, 101),
        path,
        xlabel="final mean episode length / 1000 (tau)",
        title=f"Performance profiles over {' and '.join(tasks)}",
        reps=reps,
    )


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__)
    p.add_argument(
        "--kinds",
        type=experiment.names(policy_kinds()),
        default=list(policy_kinds()),
        help="policy kinds, comma-separated",
    )
    p.add_argument("--tasks", type=experiment.names(TASKS), default=list(TASKS), help="tasks, comma-separated")
    args = p.parse_args(argv)
    kinds, tasks = args.kinds, args.tasks
    root = experiment.root(args, __file__)
    budgets = {
        "cartpole": experiment.pick(args, 200_000, 20_000, 256),
        "masked": experiment.pick(args, 400_000, 20_000, 256),
    }
    seeds = range(experiment.pick(args, args.seeds, 1, 1))
    specs = {}
    for task in tasks:
        for kind in kinds:
            seq_len = 8 if task == "masked" and kind != "mlp" else 1
            specs[(task, kind)] = [
                experiment.ppo_run(
                    args,
                    f"{task}-{kind}-s{s}",
                    reward="cartpole-report",
                    policy=kind,
                    total_steps=budgets[task],
                    seed=s,
                    seq_len=seq_len,
                    **TASKS[task],
                )
                for s in seeds
            ]
    groups = experiment.train_groups(args, root, specs)
    for task in tasks:
        print(
            plot_curves(
                {kind: groups[(task, kind)] for kind in kinds},
                os.path.join(root, f"{task}.png"),
                threshold=experiment.CONVERGED_LENGTH,
                title=f"InvertedPendulum-v5{', velocities masked' if task == 'masked' else ''}: episode length",
            )
        )
    runs, eval_steps = experiment.pick(args, (20, 128), (20, 128), (2, 128))
    rows = [
        summary_row(
            args, task, kind, dirs, [r.total for r in experiment.evaluate_runs(dirs, runs, eval_steps)], budgets[task]
        )
        for (task, kind), dirs in groups.items()
        if dirs
    ]
    experiment.write_table(
        os.path.join(root, "every_cell.csv"),
        (
            "task",
            "policy",
            "reached 950",
            "steps to 950 per seed",
            "best mean length",
            "final mean length",
            f"failures in {runs} x {eval_steps}",
            "steps/s",
            *experiment.IQM_COLUMNS,
        ),
        rows,
    )
    experiment.stats_note()
    if rows and stats.available():
        print(plot_profile(args, groups, tasks, kinds, os.path.join(root, "profile.png")))
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
