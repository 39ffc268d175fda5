"""Peer run for ``experiments/benchmarks/time_to_solve.py``: SB3's PPO or sb3-contrib's RecurrentPPO on
InvertedPendulum-v5, writing ``RUN_DIR/progress.csv`` as derl_rnn's runs do (step, time, and
episode_length: the mean of the last 20 ended episodes, after every rollout).

With ``--session SEEDS`` it is ``warm_session.py``'s peer instead: one process trains a first model
(seed SEEDS), then one per seed ``0 .. SEEDS - 1``, each stopped at its first row of a mean length of
950, and writes ``ROOT/session-ALGO.csv`` (seed, seconds from building the model, training seconds,
env steps): what a second run costs in a session where torch and SB3 are already imported.

Not part of derl_rnn: it needs ``sb3-contrib`` (which pulls in stable-baselines3 and torch), and
these are not derl_rnn dependencies. Make their venv once and hand its python to the study:

    python3 -m venv /tmp/peers/venv && /tmp/peers/venv/bin/pip install sb3-contrib "gymnasium[mujoco]"
    python experiments/benchmarks/time_to_solve.py --peers /tmp/peers/venv/bin/python

The settings are rl-zoo's tuned ones for InvertedPendulum (``hyperparams/ppo.yml`` and
``ppo_lstm.yml``, the same for both): one env, VecNormalize, 32-step rollouts, 5 epochs of
minibatches of 64, the env's own reward; torch on one thread, as derl_rnn's runs use one.
"""

import argparse
import collections
import csv
import os
import time

import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

ZOO = dict(
    n_steps=32,
    batch_size=64,
    gamma=0.999,
    learning_rate=0.000222425,
    ent_coef=1.37976e-07,
    clip_range=0.4,
    n_epochs=5,
    gae_lambda=0.9,
    max_grad_norm=0.3,
    vf_coef=0.19816,
)
SOLVED_LENGTH = 950  # time_to_solve.py's threshold on the mean episode length
ALGOS = {"sb3-ppo": (PPO, "MlpPolicy"), "sb3-recurrent-ppo": (RecurrentPPO, "MlpLstmPolicy")}


class ProgressCsv(BaseCallback):
    """A derl_rnn-like progress.csv row after every rollout."""

    def __init__(self, run_dir: str, stop_solved: bool = False):
        super().__init__()
        self.file = open(os.path.join(run_dir, "progress.csv"), "w", newline="")
        self.csv = csv.writer(self.file)
        self.csv.writerow(["step", "time", "episode_length"])
        self.lengths: collections.deque[int] = collections.deque(maxlen=20)
        self.start = time.time()
        self.stop_solved = stop_solved
        self.solved: tuple[float, int] | None = None  # (training seconds, steps) of the first solved row
        self.solved_at = 0.0  # its time.perf_counter()

    def _on_step(self) -> bool:
        self.lengths.extend(info["episode"]["l"] for info in self.locals["infos"] if "episode" in info)
        return not (self.stop_solved and self.solved)  # False ends learn()

    def _on_rollout_end(self) -> None:
        mean = sum(self.lengths) / len(self.lengths) if self.lengths else float("nan")
        seconds = round(time.time() - self.start, 3)
        self.csv.writerow([self.num_timesteps, seconds, mean])
        self.file.flush()
        if self.solved is None and mean >= SOLVED_LENGTH:
            self.solved, self.solved_at = (seconds, self.num_timesteps), time.perf_counter()


def train(algo_name: str, seed: int, run_dir: str, total_steps: int, stop_solved: bool = False) -> ProgressCsv:
    """One model of ``algo_name`` built and trained; its callback holds when it first solved."""
    os.makedirs(run_dir, exist_ok=True)
    algo, policy = ALGOS[algo_name]
    env = VecNormalize(make_vec_env("InvertedPendulum-v5", n_envs=1, seed=seed))
    model = algo(policy, env, seed=seed, device="cpu", **ZOO)
    progress = ProgressCsv(run_dir, stop_solved)
    model.learn(total_steps, callback=progress)
    progress.file.close()
    return progress


def session(algo_name: str, seeds: int, root: str, total_steps: int) -> None:
    """The first model (seed ``seeds``), then one per seed, timed from the call that builds it."""
    rows = []
    for seed in [seeds, *range(seeds)]:
        start = time.perf_counter()
        progress = train(algo_name, seed, os.path.join(root, f"{algo_name}-s{seed}-session"), total_steps, True)
        solved, seconds = progress.solved, progress.solved_at - start if progress.solved else None
        print(f"{algo_name}-s{seed}-session: {'not solved' if solved is None else f'solved in {seconds:.1f} s'}")
        rows.append([seed, seconds, *(solved or (None, None))])
    with open(os.path.join(root, f"session-{algo_name}.csv"), "w", newline="") as f:
        csv.writer(f).writerows([["seed", "seconds", "training_s", "steps"], *rows])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=ALGOS, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--run-dir", help="the run's folder (one run)")
    p.add_argument("--session", type=int, default=0, help="SEEDS: a first model, then one per seed, in one process")
    p.add_argument("--root", default=".", help="folder of a session's runs and its table")
    p.add_argument("--total-steps", type=int, default=1_000_000)
    args = p.parse_args()
    if bool(args.run_dir) == bool(args.session):
        p.error("give --run-dir (one run) or --session SEEDS")
    torch.set_num_threads(1)
    if args.session:
        session(args.algo, args.session, args.root, args.total_steps)
    else:
        train(args.algo, args.seed, args.run_dir, args.total_steps)


if __name__ == "__main__":
    main()
