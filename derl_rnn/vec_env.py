"""N envs stepped as one: the step they return (``VecStep``), and ``SerialEnvs``, which steps them
one after another in this process.

``SerialEnvs`` is what gymnasium's ``SyncVectorEnv`` does in SAME_STEP autoreset mode (env i
seeded with seed + i, an ended env reset at once, its last observation kept), with the same
numbers bit for bit (``tests/test_envs.py``), but it writes each step straight into the
arrays of a ``VecStep``. ``SyncVectorEnv`` merges every env's info dict into batched ones and
copies its outputs, and the runner would then take the episode statistics and final
observations out of those dicts again; that bookkeeping is a large share of the envs' step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from derl_rnn.envs import make_env


class VecStep(NamedTuple):
    """What ``n`` envs return for one step of theirs."""

    obs: np.ndarray  # (n, D) next observations: a new episode's first where one ended
    reward: np.ndarray  # (n,) the env's reward (the training reward, with --reward)
    terminated: np.ndarray  # (n,) bool
    truncated: np.ndarray  # (n,) bool
    episode_return: np.ndarray  # (n,) the env's own return of an episode that ended here, else 0
    episode_length: np.ndarray  # (n,) its length, else 0
    final_obs: np.ndarray  # (n, D) the last observation of an episode that ended here, else zeros

    @classmethod
    def from_gymnasium(cls, obs, reward, terminated, truncated, info: dict) -> VecStep:
        """A SAME_STEP-autoreset gymnasium vector env's step: its episode statistics come from the
        ``RecordEpisodeStatistics`` that ``make_env`` wraps innermost."""
        n = len(obs)
        ret, length, final_obs = np.zeros(n), np.zeros(n, np.int64), np.zeros_like(obs)
        if "final_info" in info:
            ended = info["final_info"]["_episode"]
            ret[ended] = info["final_info"]["episode"]["r"][ended]
            length[ended] = info["final_info"]["episode"]["l"][ended]
            final_obs[ended] = np.stack(info["final_obs"][ended])
        return cls(obs, reward, terminated, truncated, ret, length, final_obs)

    @classmethod
    def concat(cls, parts: list[VecStep]) -> VecStep:
        return parts[0] if len(parts) == 1 else cls(*(np.concatenate(f) for f in zip(*parts)))


class SerialEnvs:
    """``num_envs`` copies of ``make_env(**env_kwargs)`` (``RecordEpisodeStatistics`` innermost),
    stepped in a loop: one group for the runner, stepped when its actions are sent."""

    def __init__(self, num_envs: int, **env_kwargs):
        self.envs = [make_env(**env_kwargs) for _ in range(num_envs)]
        self.num_envs, self.groups = num_envs, [(0, num_envs)]
        self.single_observation_space = space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.obs_shape, self.obs_dtype = (num_envs, *space.shape), space.dtype

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Env i gets seed + i (None: each its own next episode)."""
        seeds = [None] * self.num_envs if seed is None else [seed + i for i in range(self.num_envs)]
        obs = np.empty(self.obs_shape, self.obs_dtype)
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            obs[i] = env.reset(seed=s)[0]
        return obs

    def send(self, group: int, actions: np.ndarray) -> None:
        n = self.num_envs
        obs, final_obs = np.empty(self.obs_shape, self.obs_dtype), np.zeros(self.obs_shape, self.obs_dtype)
        reward, terminated, truncated = np.empty(n), np.empty(n, bool), np.empty(n, bool)
        ret, length = np.zeros(n), np.zeros(n, np.int64)
        for i, env in enumerate(self.envs):
            o, reward[i], terminated[i], truncated[i], info = env.step(actions[i])
            if terminated[i] or truncated[i]:
                final_obs[i], ret[i], length[i] = o, info["episode"]["r"], info["episode"]["l"]
                o = env.reset()[0]
            obs[i] = o
        self._stepped = VecStep(obs, reward, terminated, truncated, ret, length, final_obs)

    def receive(self, group: int) -> VecStep:
        return self._stepped

    def close(self) -> None:
        for env in self.envs:
            env.close()
