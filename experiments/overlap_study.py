"""Whether ``--overlap true`` becomes PPO's default: the rule of experiments/DECISIONS.md ("When overlap
becomes the default"), written before this study ran, applied to its runs.

Each task trains 5 seeds with and without overlap, one build, the two runs of a seed one after the
other (``--workers 1`` keeps the wall times comparable): the main command's cart-pole (150k steps)
for the MLP, the GRU and ``ltc``; the masked cart-pole (``masked_cartpole.py``'s settings, 400k) for
the GRU 16 and ``ltc`` 16; POPGym's RepeatPreviousEasy at ``--preset popgym`` for the GRU 64 (500k,
a mean return of 0.9). It needs the extras ``popgym`` and ``stats``. Per task and mode: the seeds
that reach the threshold, the IQM of the steps to it (a seed that never does counts as the budget),
the seeds whose mean over the last 50k steps holds it, and the median wall time to it (the progress
log's clock). Writes ``ROOT/summary.csv`` and prints the rule's verdict, criterion by criterion: a
criterion that fails on the tasks run so far fails the rule, whatever the others give.

    python experiments/overlap_study.py --workers 1 [--tasks cartpole-gru,masked-ltc] [--seeds 5]
"""

from __future__ import annotations

import os
import sys

import numpy as np

from derl_rnn.analysis import stats
from derl_rnn.analysis.curves import first_reach, read_curve
from derl_rnn.studies import experiment

# task -> (PPOConfig fields, the curve, its threshold); presets and steps as the rule names them
TASKS: dict[str, tuple[dict, str, float]] = {
    "cartpole-mlp": (dict(policy="mlp", total_steps=150_000), "episode_length", 950.0),
    "cartpole-gru": (dict(policy="gru", total_steps=150_000), "episode_length", 950.0),
    "cartpole-ltc": (dict(policy="ltc", total_steps=150_000), "episode_length", 950.0),
    "masked-gru": (
        dict(preset="cartpole-report", policy="gru", units=16, mask_obs="2,3", seq_len=8, total_steps=400_000),
        "episode_length",
        950.0,
    ),
    "masked-ltc": (
        dict(preset="cartpole-report", policy="ltc", units=16, mask_obs="2,3", seq_len=8, total_steps=400_000),
        "episode_length",
        950.0,
    ),
    "repeat-previous-gru": (
        dict(preset="popgym", env="popgym:popgym-RepeatPreviousEasy-v0", policy="gru", units=64, total_steps=500_224),
        "episode_return",
        0.9,
    ),
}
MODES = {"sync": False, "overlap": True}
HELD_STEPS = 50_000  # "holds it": the mean over the run's last 50k steps


def task_result(run_dirs: list[str], curve: str, threshold: float, budget: int, reps: int = stats.REPS) -> dict:
    """The rule's numbers for one task and mode, over its seeds."""
    reached, held, wall = [], 0, []
    for d in run_dirs:
        steps, ys = read_curve(d, curve)
        first = first_reach(steps, ys, threshold)
        reached.append(first)
        held += bool(ys[steps >= steps[-1] - HELD_STEPS].mean() >= threshold)
        if first is not None:
            t_steps, times = read_curve(d, "time")
            wall.append(float(times[np.searchsorted(t_steps, first)]))
    to_threshold = [budget if r is None else r for r in reached]
    iqm = stats.iqm_ci(to_threshold, reps=reps)
    return dict(
        reached=sum(r is not None for r in reached),
        seeds=len(run_dirs),
        iqm_steps=iqm[0],
        iqm_cell=stats.format_ci(*iqm),
        held=held,
        median_wall=float(np.median(wall)) if wall else None,
        per_seed=" / ".join("-" if r is None else str(int(r)) for r in reached),
    )


def verdict(results: dict[str, dict[str, dict]]) -> list[tuple[str, bool]]:
    """The rule's four criteria, each over every task -> (criterion, passed)."""
    both = [(r["sync"], r["overlap"]) for r in results.values()]

    def faster(s: dict, o: dict) -> bool:
        return s["median_wall"] is not None and o["median_wall"] is not None and o["median_wall"] < s["median_wall"]

    return [
        ("1. as many seeds reach the threshold", all(o["reached"] >= s["reached"] for s, o in both)),
        ("2. IQM steps to it within 1.2x", all(o["iqm_steps"] <= 1.2 * s["iqm_steps"] for s, o in both)),
        ("3. as many seeds hold it", all(o["held"] >= s["held"] for s, o in both)),
        ("4. a lower median wall time to it on every task", all(faster(s, o) for s, o in both)),
    ]


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__)
    p.set_defaults(seeds=5)
    p.add_argument("--tasks", type=experiment.names(TASKS), default=list(TASKS), help="tasks to train")
    args = p.parse_args(argv)
    if not stats.available():
        p.error('the IQM of the rule needs rliable: pip install -e ".[stats]"')
    root = experiment.root(args, __file__)
    seeds = range(experiment.pick(args, args.seeds, 2, 1))
    specs, budgets = {}, {}
    for task in args.tasks:
        fields = dict(TASKS[task][0])
        preset = fields.pop("preset", "")
        budgets[task] = experiment.pick(args, fields.pop("total_steps"), 20_480, 512)
        for s in seeds:  # a seed's two modes one after the other, so both meet the same machine
            for mode, overlap in MODES.items():
                run = experiment.ppo_run(
                    args, f"{task}-{mode}-s{s}", preset, **fields, total_steps=budgets[task], seed=s, overlap=overlap
                )
                specs[(task, mode, s)] = [run]
    done = experiment.train_groups(args, root, specs)
    reps = experiment.pick(args, stats.REPS, stats.REPS, 100)
    results: dict[str, dict[str, dict]] = {}
    rows = []
    for task in args.tasks:
        _, curve, threshold = TASKS[task]
        for mode in MODES:
            dirs = [d for s in seeds for d in done[(task, mode, s)]]
            if len(dirs) < len(seeds):  # a run failed: the study says so above, and the rule waits
                continue
            r = results.setdefault(task, {})[mode] = task_result(dirs, curve, threshold, budgets[task], reps)
            wall = "-" if r["median_wall"] is None else f"{r['median_wall']:.1f}"
            rows.append(
                (
                    task,
                    mode,
                    f"{r['reached']}/{r['seeds']}",
                    r["per_seed"],
                    r["iqm_cell"],
                    f"{r['held']}/{r['seeds']}",
                    wall,
                )
            )
    header = ("task", "mode", "reached", "steps to it per seed", "IQM steps [95% CI]", "held", "median wall s to it")
    experiment.write_table(os.path.join(root, "summary.csv"), header, rows)
    complete = {t: r for t, r in results.items() if len(r) == len(MODES)}
    passed = verdict(complete) if complete else []
    for criterion, ok in passed:
        print(f"{criterion}: {'pass' if ok else 'FAIL'} ({', '.join(complete)})")
    if not all(ok for _, ok in passed):  # a criterion failed on some task: no other task can undo it
        print("the rule fails: --overlap stays an option (off)")
    elif len(complete) < len(TASKS):
        print(f"the rule needs every task: {len(complete)} of {len(TASKS)} have both modes; no verdict yet")
    else:
        print("the rule passes: --overlap true may become PPO's default")
    return 0


if __name__ == "__main__":
    sys.exit(main())
