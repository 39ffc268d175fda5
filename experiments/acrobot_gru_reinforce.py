"""The blog's study: masked REINFORCE with a 16-unit GRU on Acrobot-v1, episode length vs iterations.

Three seeds of ``--alg reinforce --policy gru`` with the blog's settings (derl_rnn's
REINFORCE defaults: sequences of 10, entropy 0.01, RMSProp 0.01 x0.9 every 1000
updates, one episode per update, 500 steps at most). The blog's claim to compare
with: about 100 steps per episode after training. Writes ``ROOT/episode_length.png``
(one iteration = one update = one episode) and ``ROOT/final.csv``.

    python experiments/acrobot_gru_reinforce.py [--quick | --tiny] [--workers N]
"""

import os
import sys

from derl_rnn.analysis.curves import plot_curves, read_curve
from derl_rnn.config import ReinforceConfig
from derl_rnn.studies import experiment
from derl_rnn.studies.launcher import RunSpec

BLOG_CLAIM = 100  # steps per episode after training


def main(argv: list[str] | None = None) -> int:
    p = experiment.parser(__doc__)
    args = p.parse_args(argv)
    root = experiment.root(args, __file__)
    steps = experiment.pick(args, full=500_000, quick=20_000, tiny=1_000)
    seeds = range(experiment.pick(args, args.seeds, min(args.seeds, 2), 1))
    specs = [
        RunSpec(
            f"gru-s{s}",
            ReinforceConfig(env="Acrobot-v1", policy="gru", units=16, seq_len=10, total_steps=steps, seed=s),
        )
        for s in seeds
    ]
    dirs = experiment.train_groups(args, root, {"gru": specs})["gru"]
    if not dirs:
        return 1
    print(
        plot_curves(
            {"GRU 16, REINFORCE": dirs},
            os.path.join(root, "episode_length.png"),
            x="update",
            threshold=BLOG_CLAIM,
            title="Acrobot-v1: episode length vs iterations (lower is better)",
        )
    )
    rows = []
    for d in dirs:
        updates, length = read_curve(d, "episode_length", "update")
        rows.append((os.path.basename(d), int(updates[-1]), round(float(length[-1]), 1)))
    experiment.write_table(
        os.path.join(root, "final.csv"), ("run", "iterations", "mean episode length, last 20 episodes"), rows
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
