"""The ``envpool`` backend: EnvPool's C++ vector envs (the ``envpool`` extra).

EnvPool steps its envs on C++ threads, without gymnasium's Python wrappers. Where it
differs from the gymnasium envs that ``envs.make.make_base_env`` builds, this adapter makes it the same:

- It resets an ended env on the *next* step, ignoring that step's action. Here an ended
  env is reset at once (``reset(env_id)``), so every stored step is a real one and the final
  observation is the ended episode's own, as with gymnasium's SAME_STEP autoreset.
- It draws the random initial states with its own generator: a seed gives other episodes
  than in gymnasium (the dynamics are the same; ``tests/test_envpool.py`` checks both).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from derl_rnn.envs.backends.base import VecStep
from derl_rnn.envs.make import make_base_env
from derl_rnn.envs.spec import EnvSpec


class EnvPoolEnvs:
    """``num_envs`` EnvPool envs of ``spec.id``."""

    def __init__(self, spec: EnvSpec, num_envs: int, max_episode_steps: int | None = None):
        env_id = spec.id
        try:
            import envpool
        except ImportError:
            raise ValueError('--vec-env envpool needs EnvPool: pip install -e ".[envpool]"') from None
        if env_id not in envpool.list_all_envs():
            raise ValueError(f"EnvPool has no env {env_id!r}; use --vec-env serial, or one of envpool.list_all_envs()")
        if spec.kwargs:
            raise ValueError(f"--vec-env envpool makes its envs without --env-kwargs; leave out {spec.kwargs}")
        probe = make_base_env(spec)  # the spaces, and the checks, of gymnasium's env
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        space = probe.observation_space
        if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 1):
            raise ValueError(f"--vec-env envpool steps envs that observe a 1-d Box; {env_id!r} observes {space}")
        self.max_episode_steps = max_episode_steps or probe.spec.max_episode_steps
        probe.close()
        self.make = envpool.make
        self.env_id, self.num_envs = env_id, num_envs
        self.pool = None

    def reset(self, seed: int | None = None) -> np.ndarray:
        """A seed makes a new pool (env i seeded with seed + i); None resets the envs where they are."""
        if self.pool is None or seed is not None:
            kwargs = {"max_episode_steps": self.max_episode_steps} if self.max_episode_steps else {}
            self.pool = self.make(self.env_id, env_type="gymnasium", num_envs=self.num_envs, seed=seed or 0, **kwargs)
        return self.pool.reset()[0]

    def step(self, actions: np.ndarray) -> VecStep:
        obs, reward, terminated, truncated, _ = self.pool.step(actions)
        done = terminated | truncated
        final_obs = np.zeros_like(obs)
        if done.any():
            ended = np.flatnonzero(done)
            final_obs[ended] = obs[ended]
            first, info = self.pool.reset(ended.astype(np.int32))
            obs[info["env_id"]] = first
        return VecStep(obs, reward, terminated, truncated, final_obs)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
