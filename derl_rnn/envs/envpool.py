"""EnvPool's C++ vector envs as the runner's envs: ``--envpool true`` (the ``envpool`` extra).

EnvPool steps its envs on C++ threads, without gymnasium's Python wrappers. Where it
differs from the gymnasium envs that ``envs.make.make_env`` builds, this adapter makes it the same:

- It resets an ended env on the *next* step, ignoring that step's action. Here an ended
  env is reset at once (``reset(env_id)``), so every stored step is a real one and the final
  observation is the ended episode's own, as with gymnasium's SAME_STEP autoreset.
- It has no wrappers: the episode statistics, the cart-pole-report reward and the masked
  observation entries are applied here, with the functions ``make_env`` uses.
- It draws the random initial states with its own generator: a seed gives other episodes
  than in gymnasium (the dynamics are the same; ``tests/test_envpool.py`` checks both).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from derl_rnn.envs.make import make_env, observation_mask
from derl_rnn.envs.serial import VecStep
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.envs.wrappers import report_reward


class EnvPoolEnvs:
    """``num_envs`` EnvPool envs of ``spec.id`` as one group, stepped when its actions are sent."""

    def __init__(self, spec: EnvSpec, num_envs: int, max_episode_steps: int | None = None):
        env_id = spec.id
        try:
            import envpool
        except ImportError:
            raise ValueError('--envpool true needs EnvPool: pip install -e ".[envpool]"') from None
        if env_id not in envpool.list_all_envs():
            raise ValueError(f"EnvPool has no env {env_id!r}; use --envpool false, or one of envpool.list_all_envs()")
        if spec.kwargs:
            raise ValueError(f"--envpool true makes its envs without --env-kwargs; leave out {spec.kwargs}")
        probe = make_env(spec)  # the spaces, and the checks, of gymnasium's env
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        space = probe.observation_space
        if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 1):
            raise ValueError(f"--envpool true steps envs that observe a 1-d Box; {env_id!r} observes {space}")
        self.max_episode_steps = max_episode_steps or probe.spec.max_episode_steps
        probe.close()
        self.make = envpool.make
        self.env_id, self.num_envs, self.groups = env_id, num_envs, [(0, num_envs)]
        self.keep = observation_mask(self.single_observation_space.shape[0], spec.mask_obs)
        self.q = spec.control_penalty if spec.reward == "cartpole-report" else None
        self.pool = None

    def reset(self, seed: int | None = None) -> np.ndarray:
        """A seed makes a new pool (env i seeded with seed + i); None resets the envs where they are."""
        if self.pool is None or seed is not None:
            kwargs = {"max_episode_steps": self.max_episode_steps} if self.max_episode_steps else {}
            self.pool = self.make(self.env_id, env_type="gymnasium", num_envs=self.num_envs, seed=seed or 0, **kwargs)
        obs, _ = self.pool.reset()
        self.episode_return, self.episode_length = np.zeros(self.num_envs), np.zeros(self.num_envs, np.int64)
        return obs * self.keep

    def send(self, group: int, actions: np.ndarray) -> None:
        obs, env_reward, terminated, truncated, _ = self.pool.step(actions)
        self.episode_return += env_reward
        self.episode_length += 1
        done = terminated | truncated
        final_obs = np.zeros_like(obs)
        ret, length = np.where(done, self.episode_return, 0.0), np.where(done, self.episode_length, 0)
        if done.any():
            ended = np.flatnonzero(done)
            final_obs[ended] = obs[ended]
            first, info = self.pool.reset(ended.astype(np.int32))
            obs[info["env_id"]] = first
            self.episode_return[ended], self.episode_length[ended] = 0.0, 0
        reward = env_reward if self.q is None else report_reward(terminated, actions, self.q)
        self._stepped = VecStep(obs * self.keep, reward, terminated, truncated, ret, length, final_obs * self.keep)

    def receive(self, group: int) -> VecStep:
        return self._stepped

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
