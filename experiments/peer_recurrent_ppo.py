"""Peer measurement: sb3-contrib's RecurrentPPO at derl_rnn's settings, end-to-end steps/s and the result.

A reference point for derl_rnn's speed and results (issue #36, "side by side"), not part of derl_rnn:
it needs ``sb3-contrib``, ``popgym`` and ``minigrid`` (which pull in torch and stable-baselines3),
and these are not derl_rnn dependencies. Run it in a separate virtual environment that has them
(torch's CPU wheel suffices: install it first), from the repository root:

    python3 -m venv /work/peers-venv && /work/peers-venv/bin/pip install sb3-contrib popgym minigrid
    /work/peers-venv/bin/python experiments/peer_recurrent_ppo.py --task repeat-previous --seed 0
    /work/peers-venv/bin/python experiments/peer_recurrent_ppo.py --task minigrid-memory --steps 204800

Tasks, each at the settings of a derl_rnn preset, as closely as RecurrentPPO allows:

- ``repeat-previous``: ``popgym-RepeatPreviousEasy-v0`` at ``--preset popgym`` (the study
  ``experiments/popgym_memory.py``'s GRU row). 16 envs x 128 steps, 10 epochs x 32 minibatches
  (batch_size 64), lr 3e-4 annealed linearly to 0, gamma 0.99, GAE lambda 0.95, clip 0.2 (the value
  too), entropy 0, max grad norm 0.5, Adam eps 1e-5, rewards divided by the running std of the
  discounted return and the float observation parts normalised (``VecNormalize``), the previous
  action and reward observed (``PreviousActionReward``, derl_rnn's ``--obs-extras``). The result:
  MMER as the study computes it (after every rollout the mean return of the last 20 finished
  episodes; its maximum over training) and its last value, the final mean.
- ``minigrid-memory``: ``MiniGrid-MemoryS9-v0`` at ``--preset minigrid-memory``: a 3x3 view, the three
  navigation actions (``NavigationActions``), the view alone as float32 numbers (``ImgObsWrapper``,
  ``DtypeObservation``) normalised by running statistics (``VecNormalize``, as derl_rnn's
  ``--norm-obs``), ``MlpLstmPolicy`` on its 27 values, 16 envs x 256 steps, 4 epochs x 8 minibatches
  (batch_size 512), a constant lr of 2e-4, entropy 0.001, the preset's value coefficient 0.5, no
  reward normalisation. The result: the success rate (return > 0) and the mean return of the last
  100 finished training episodes.

Where RecurrentPPO differs (it cannot be set otherwise): an LSTM (it has no GRU) of the preset's
units, the critic an LSTM of its own as derl_rnn's ``--critic same`` (its default ``shared_lstm=False``),
the heads linear on the LSTM's output (``net_arch`` empty); it trains on whole stretches of each
minibatch's contiguous steps (up to an episode, or the batch) rather than derl_rnn's ``--seq-len``
chunks; its value loss is the mean squared error of the clipped value alone, where derl_rnn's is half
the larger of the clipped and unclipped errors, so ``vf_coef`` is half the preset's (the same weight
on the error); rewards after normalisation are clipped to +-10 (VecNormalize's), derl_rnn's not.
It prints the total env steps, the wall time of ``learn()``, steps/s, the result, then one SUMMARY
line; after every rollout it prints the step, the time and the metric's window (``--curve PATH``: as CSV too).
"""

from __future__ import annotations

import argparse
import collections
import csv
import time

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

N_ENVS = 16


class PreviousActionReward(gym.Wrapper):
    """derl_rnn's ``--obs-extras``: a Dict of the env's observation (``obs``), the previous action
    (``prev_action``, in the action space: SB3 one-hots a Discrete one) and reward (``prev_reward``,
    1-d float); at an episode's first step action 0 and reward 0."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Dict(
            {
                "obs": env.observation_space,
                "prev_action": env.action_space,
                "prev_reward": gym.spaces.Box(-np.inf, np.inf, (1,), np.float32),
            }
        )

    def _with(self, obs, action, reward: float) -> dict:
        return {"obs": obs, "prev_action": action, "prev_reward": np.array([reward], np.float32)}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._with(obs, 0, 0.0), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with(obs, int(action), float(reward)), reward, terminated, truncated, info


class NavigationActions(gym.ActionWrapper):
    """MiniGrid's actions 0, 1, 2 alone (left, right, forward), as derl_rnn's wrapper of that name."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        actions = env.unwrapped.actions
        assert [actions.left, actions.right, actions.forward] == [0, 1, 2]
        self.action_space = gym.spaces.Discrete(3)

    def action(self, action):
        return action


class Tracker(BaseCallback):
    """After every rollout, the mean return of the last ``window`` finished episodes (the Monitor's),
    as derl_rnn's trainer logs it after every update."""

    def __init__(self, window: int, path: str = "") -> None:
        super().__init__()
        self.recent: collections.deque = collections.deque(maxlen=window)
        self.curve: list[tuple[int, float, float]] = []  # (step, mean return, success rate)
        self.episodes = 0
        self.start = time.perf_counter()
        self.file = open(path, "w", newline="") if path else None  # closed in main()
        if self.file:
            self.writer = csv.writer(self.file)
            self.writer.writerow(("step", "seconds", "mean_return", "success"))

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self.recent.append(float(info["episode"]["r"]))
                self.episodes += 1
        return True

    def _on_rollout_end(self) -> None:
        if not self.recent:
            return
        r = np.array(self.recent)
        row = (self.num_timesteps, float(r.mean()), float(np.mean(r > 0)))
        self.curve.append(row)
        seconds = time.perf_counter() - self.start
        best = max(c[1] for c in self.curve)
        print(
            f"step {row[0]} {seconds:.0f} s ({row[0] / seconds:.1f} steps/s): last {r.size} episodes' mean return "
            f"{row[1]:.3f}, success {row[2]:.2f}; highest mean so far {best:.3f}",
            flush=True,
        )
        if self.file:
            self.writer.writerow((row[0], f"{seconds:.1f}", f"{row[1]:.4f}", f"{row[2]:.4f}"))
            self.file.flush()


TASKS = {
    "repeat-previous": dict(
        env_id="popgym-RepeatPreviousEasy-v0",
        steps=500_224,  # the POPGym study's budget per run
        units=64,
        n_steps=128,
        minibatches=32,
        n_epochs=10,
        lr=3e-4,
        ent_coef=0.0,
        vf_coef=0.5,
        norm_reward=True,
        anneal=True,
        window=20,
    ),
    "minigrid-memory": dict(
        env_id="MiniGrid-MemoryS9-v0",
        steps=2_000_896,  # the preset's budget
        units=256,
        n_steps=256,
        minibatches=8,
        n_epochs=4,
        lr=2e-4,
        ent_coef=0.001,
        vf_coef=0.5,
        norm_reward=False,
        anneal=False,
        window=100,
    ),
}


def make_env(task: str, env_id: str):
    if task == "repeat-previous":
        import popgym  # noqa: F401  (importing it registers the popgym-* envs)

        return lambda: PreviousActionReward(Monitor(gym.make(env_id)))
    import minigrid  # noqa: F401  (importing it registers the MiniGrid-* envs)
    from minigrid.wrappers import ImgObsWrapper

    view = lambda: ImgObsWrapper(NavigationActions(Monitor(gym.make(env_id, agent_view_size=3))))
    return lambda: gym.wrappers.DtypeObservation(view(), np.float32)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=tuple(TASKS), required=True)
    p.add_argument("--steps", type=int, help="total env steps (default: the derl_rnn study's, 500224 / 2000896)")
    p.add_argument("--anneal-over", type=int, help="repeat-previous: steps over which lr falls to 0 (default: 500224)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    p.add_argument("--curve", default="", help="also write the progress after every rollout to this CSV")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    t = TASKS[args.task]
    steps = args.steps or t["steps"]
    horizon = args.anneal_over or t["steps"]
    torch.set_num_threads(args.threads)
    env = DummyVecEnv([make_env(args.task, t["env_id"])] * N_ENVS)
    env.seed(args.seed)
    if args.task == "repeat-previous":  # derl_rnn normalises float Box parts only: not the one-hots
        env = VecNormalize(env, norm_obs=True, norm_obs_keys=["prev_reward"], norm_reward=True, gamma=0.99)
    else:
        env = VecNormalize(env, norm_obs=True, norm_reward=False, gamma=0.99)
    policy_kwargs = dict(lstm_hidden_size=t["units"], shared_lstm=False, enable_critic_lstm=True, net_arch=[])
    lr0 = t["lr"]
    # SB3 passes the progress left of this learn(); derl_rnn anneals over the preset's budget
    lr = (lambda left: lr0 * max(0.0, 1.0 - (1.0 - left) * steps / horizon)) if t["anneal"] else lr0
    policy = "MultiInputLstmPolicy" if args.task == "repeat-previous" else "MlpLstmPolicy"
    model = RecurrentPPO(
        policy,
        env,
        n_steps=t["n_steps"],
        batch_size=N_ENVS * t["n_steps"] // t["minibatches"],
        n_epochs=t["n_epochs"],
        learning_rate=lr,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        clip_range_vf=0.2,
        ent_coef=t["ent_coef"],
        vf_coef=t["vf_coef"] / 2,  # SB3's value loss is the squared error; derl_rnn's half of it
        max_grad_norm=0.5,
        policy_kwargs=policy_kwargs,  # Adam's eps is SB3's default for PPO, 1e-5
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    tracker = Tracker(t["window"], args.curve)
    start = tracker.start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=tracker)
    wall = time.perf_counter() - start
    env.close()

    done = model.num_timesteps  # whole rollouts: a multiple of 16 x n_steps at or above --steps
    curve = np.array(tracker.curve) if tracker.curve else np.full((1, 3), np.nan)
    if tracker.file:
        tracker.file.close()
    print(f"total env steps: {done}")
    print(f"learn() wall seconds: {wall:.1f}")
    print(f"steps/s: {done / wall:.1f}")
    name = f"sb3-contrib RecurrentPPO {policy} LSTM {t['units']} {t['env_id']} seed={args.seed}"
    rate = f"steps={done} wall_s={wall:.1f} steps_per_s={done / wall:.1f} episodes={tracker.episodes}"
    if args.task == "repeat-previous":
        mmer, final = float(np.nanmax(curve[:, 1])), float(curve[-1, 1])
        at = int(curve[np.nanargmax(curve[:, 1]), 0]) if tracker.curve else -1
        print(f"MMER (max over rollouts of the last 20 episodes' mean return): {mmer:.3f} at step {at}")
        print(f"final mean return (last 20 episodes): {final:.3f}")
        print(f"SUMMARY {name}: {rate} mmer={mmer:.3f} final={final:.3f}")
    else:
        recent = np.array(tracker.recent)
        success = float(np.mean(recent > 0)) if recent.size else float("nan")
        mean_return = float(np.mean(recent)) if recent.size else float("nan")
        best = float(np.nanmax(curve[:, 2]))
        print(f"last {recent.size} episodes: success rate {success:.3f}, mean return {mean_return:.3f}")
        print(f"highest success rate of the last 100 episodes over training: {best:.3f}")
        print(f"SUMMARY {name}: {rate} success={success:.3f} mean_return={mean_return:.3f} best_success={best:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
