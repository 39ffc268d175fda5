"""Report figs. 8-12 for a small and a large LTC policy: portraits, neuron responses, activations, cell.

Trains a 5- and a 32-neuron policy of the report's LTC (``--neurons``) with the report's PPO settings on the cart-pole
(or takes trained runs with ``--run-dir``), then writes to ``ROOT/figures/`` for each:
phase and value portraits over (alpha, alpha_dot) and (x, x_dot) with the inner state
at 0 (figs. 10, 12), each neuron's response over (alpha, alpha_dot) for inner states
-1 to 1 (fig. 11), observations, actions and neuron states along one episode (fig. 8)
and the drawing of the cell's connections and time constants (fig. 9).

    python experiments/portraits.py [--quick | --tiny] [--neurons 5,32 | --run-dir RUN_DIR ...]
"""

import os
import sys

from derl_rnn.analysis.activations import plot_activations
from derl_rnn.analysis.agent import Agent
from derl_rnn.analysis.cell_drawing import draw_cell
from derl_rnn.analysis.portraits import plot_portraits
from derl_rnn.analysis.responses import plot_responses
from derl_rnn.run_files import run_folder
from derl_rnn.studies import experiment

FIGURES = {"portraits": plot_portraits, "responses": plot_responses, "activations": plot_activations, "cell": draw_cell}


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__, seeds=False)
    p.add_argument("--run-dir", nargs="*", default=[], help="trained runs to draw instead of training")
    p.add_argument("--neurons", type=experiment.positive_ints, default=(5, 32), help="the LTCs to train: neurons")
    args = p.parse_args(argv)
    for run_dir in args.run_dir:
        if not run_folder.is_run(run_dir):
            p.error(f"--run-dir {run_dir!r} is not a trained run (it needs config.json and checkpoint.npz)")
    root = experiment.root(args, __file__)
    run_dirs = args.run_dir
    if not run_dirs:
        steps = experiment.pick(args, full=400_000, quick=20_000, tiny=256)
        specs = [experiment.cartpole_run(args, f"ltc_report{n}-s0", "ltc_report", n, steps, 0) for n in args.neurons]
        run_dirs = experiment.train_groups(args, root, {"runs": specs})["runs"]
    for run_dir in run_dirs:
        agent = Agent.load(run_dir)
        name = os.path.basename(os.path.normpath(run_dir))
        for kind, draw in FIGURES.items():
            try:
                print(draw(agent, os.path.join(root, "figures", f"{name}_{kind}.png")))
            except ValueError as e:  # e.g. no cell drawing for a GRU
                print(f"{name}: no {kind} figure: {e}")
    return 0 if run_dirs else 1


if __name__ == "__main__":
    sys.exit(main())
