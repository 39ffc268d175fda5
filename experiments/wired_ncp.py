"""A wired policy on the report's task: an AutoNCP synaptic LTC of 19 neurons vs the fully connected one and a GRU.

Issue #24 item 3. The actor is ncps's LTC with per-synapse parameters (``ltc_synaptic``) of 19
neurons, wired by ncps's ``AutoNCP(19, output_size=1, sparsity_level=0.5)``: sensory -> inter ->
command -> motor neurons, sparse, with fixed synapse polarities, one motor neuron per action
dimension (InvertedPendulum-v5 has one), read out by the policy head's affine map to the
Gaussian mean. Beside it, at the same size and settings: the fully connected synaptic LTC (ncps's
``FullyConnected(19, output_dim=1)``: every synapse, one motor neuron), a GRU of 19 units, and
the same AutoNCP wiring of CfC neurons (``--policy cfc --wiring autoncp``, ncps's WiredCfCCell) and
its fully connected twin (``--wiring full``: one layer, every synapse, one motor neuron), and of the
package's LTC (``--policy ltc --wiring autoncp``: its weights kept to the synapses, no polarities).
Every actor has the same critic: an MLP of 2x19 on the cart-pole, a GRU of 19 units on the masked
cart-pole (an MLP critic sees no velocities there; in the pilot it left the AutoNCP at a best mean length
of 466 and 306 at 250k). The synaptic LTCs integrate with the fused semi-implicit step (6 unfolds); RK4
overflows on this stiff cell at larger sizes.

Two tasks, both InvertedPendulum-v5 with the report's reward and PPO settings (the preset
``cartpole-report``) but lr 1e-3 (the package's default for the ODE cells; the report's 2e-4 left
the AutoNCP at a mean length of 319 after 100k steps in the pilot): the cart-pole (150k steps,
5 seeds, L = 1) and the masked cart-pole (``--mask-obs 2,3``, velocities hidden; 300k steps, 3
seeds, truncated BPTT over L = 8). Writes ``ROOT/{cartpole,masked}.png`` (mean episode length of the
last 20 episodes against env steps, mean and band across seeds) and ``ROOT/wired_ncp.csv``: per task
and policy, the seeds that reached a mean length of 950, the env steps when each first did, the best
and the final mean length per seed, the median steps/s, and the IQMs across seeds with their 95%
bootstrap intervals (with the ``stats`` extra).

    python experiments/wired_ncp.py [--quick | --tiny] [--workers N] [--seeds N]
        [--policies autoncp,full,gru,autoncp_cfc,full_cfc,autoncp_ltc] [--tasks cartpole,masked]
"""

import argparse
import dataclasses
import os
import sys

import numpy as np

from derl_rnn.analysis.curves import plot_curves, read_curve
from derl_rnn.cli import positive_int
from derl_rnn.config import OdeOptions
from derl_rnn.studies import experiment
from derl_rnn.studies.runs import RunSpec

NEURONS = 19
ACTIONS = 1  # InvertedPendulum-v5's action size: the motor neurons
LTC_ODE = OdeOptions(solver="semi_implicit")
TINY_LTC_ODE = OdeOptions(solver="semi_implicit", unfolds=1)  # --tiny: Euler overflows on this cell
POLICIES = {  # name -> (label, PPOConfig fields)
    "autoncp": (
        f"AutoNCP {NEURONS}",
        {
            "policy": "ltc_synaptic",
            "wiring": "autoncp",
            "wiring_args": {"output_size": ACTIONS, "sparsity_level": 0.5},
            "ode": LTC_ODE,
        },
    ),
    "full": (
        f"full synaptic LTC {NEURONS}",
        {
            "policy": "ltc_synaptic",
            "wiring": "full",
            "wiring_args": {"output_dim": ACTIONS},
            "ode": LTC_ODE,
        },
    ),
    "gru": (f"GRU {NEURONS}", {"policy": "gru"}),
    "autoncp_cfc": (  # the same wiring, CfC neurons (ncps's WiredCfCCell)
        f"AutoNCP CfC {NEURONS}",
        {"policy": "cfc", "wiring": "autoncp", "wiring_args": {"output_size": ACTIONS, "sparsity_level": 0.5}},
    ),
    "full_cfc": (f"full CfC {NEURONS}", {"policy": "cfc", "wiring": "full", "wiring_args": {"output_dim": ACTIONS}}),
    "autoncp_ltc": (  # the same wiring of the package's LTC (per-neuron, centred; rk4 x6)
        f"AutoNCP LTC {NEURONS}",
        {"policy": "ltc", "wiring": "autoncp", "wiring_args": {"output_size": ACTIONS, "sparsity_level": 0.5}},
    ),
}
TASKS = {  # name -> (title, PPOConfig fields, full budget, default seeds)
    "cartpole": ("InvertedPendulum-v5", {"seq_len": 1, "critic": "mlp"}, 150_000, 5),
    "masked": (
        "InvertedPendulum-v5, velocities masked (L = 8)",
        {"mask_obs": "2,3", "seq_len": 8, "critic": "gru"},
        300_000,
        3,
    ),
}
LR = 1e-3


def tiny_ode(args: argparse.Namespace, policy: dict, spec: RunSpec) -> RunSpec:
    """At --tiny, the LTCs keep the semi-implicit step at one unfold (the smoke test's Euler overflows)."""
    if not args.tiny or "ode" not in policy:
        return spec
    return dataclasses.replace(spec, config=dataclasses.replace(spec.config, ode=TINY_LTC_ODE))


def summary_row(args: argparse.Namespace, task: str, label: str, dirs: list[str], budget: int) -> tuple:
    cells, reached, finals = experiment.seed_cells(dirs)
    return (
        task,
        label,
        *cells,
        f"{np.median([read_curve(d, 'steps_per_s')[1][-1] for d in dirs]):.0f}",
        *experiment.iqm_cells(args, reached, finals, budget),
    )


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__, seeds=False)
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=None,
        help="seeds per setting (default: 5 unmasked, 3 masked; --quick, --tiny: 1)",
    )
    p.add_argument(
        "--policies",
        type=experiment.names(POLICIES),
        default=list(POLICIES),
        help="comma-separated",
    )
    p.add_argument(
        "--tasks",
        type=experiment.names(TASKS),
        default=list(TASKS),
        help="comma-separated",
    )
    args = p.parse_args(argv)
    root = experiment.root(args, __file__)
    specs, budgets = {}, {}
    for task in args.tasks:
        _, fields, full, default_seeds = TASKS[task]
        budgets[task] = experiment.pick(args, full, 20_000, 256)
        seeds = range(experiment.pick(args, args.seeds or default_seeds, 1, 1))
        for name in args.policies:
            label, policy = POLICIES[name]
            specs[(task, label)] = [
                tiny_ode(
                    args,
                    policy,
                    experiment.ppo_run(
                        args,
                        f"{task}-{name}{NEURONS}-s{s}",
                        experiment.REPORT_PPO,
                        **policy,
                        **fields,
                        units=NEURONS,
                        lr=LR,
                        total_steps=budgets[task],
                        seed=s,
                    ),
                )
                for s in seeds
            ]
    groups = experiment.train_groups(args, root, specs)
    for task in args.tasks:
        print(
            plot_curves(
                {label: dirs for (t, label), dirs in groups.items() if t == task},
                os.path.join(root, f"{task}.png"),
                threshold=experiment.CONVERGED_LENGTH,
                title=f"{TASKS[task][0]}: episode length, {NEURONS}-neuron policies",
            )
        )
    rows = [summary_row(args, task, label, dirs, budgets[task]) for (task, label), dirs in groups.items() if dirs]
    experiment.write_table(
        os.path.join(root, "wired_ncp.csv"),
        (
            "task",
            "policy",
            "reached 950",
            "steps to 950 per seed",
            "best mean length per seed",
            "final mean length per seed",
            "steps/s",
            *experiment.IQM_COLUMNS,
        ),
        rows,
    )
    experiment.stats_note()
    return 0 if any(groups.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
