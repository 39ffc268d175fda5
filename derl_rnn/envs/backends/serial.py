"""``SerialEnvs``: the ``serial`` backend, N envs stepped one after another in this process.

It is what gymnasium's ``SyncVectorEnv`` does in SAME_STEP autoreset mode (env i
seeded with seed + i, an ended env reset at once, its last observation kept), with the same
numbers bit for bit (``tests/test_envs.py``), but it writes each step straight into the
arrays of a ``VecStep``. ``SyncVectorEnv`` merges every env's info dict into batched ones and
copies its outputs, and the final observations would then be taken out of those dicts again;
that bookkeeping is a large share of the envs' step.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from derl_rnn.data.spaces import Obs, allocate, put
from derl_rnn.envs.backends.base import VecStep, env_failure
from derl_rnn.envs.make import make_base_env
from derl_rnn.envs.spec import EnvSpec


class SerialEnvs:
    """``num_envs`` copies of ``make_base_env(spec)``, stepped in a loop."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        self.envs = [make_base_env(spec) for _ in range(num_envs)]
        self.id, self.num_envs = spec.id, num_envs
        self.single_observation_space = space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        # in the dtypes the env gives (a Box's own), for the normaliser to convert
        self.leaves = space.spaces if isinstance(space, gym.spaces.Dict) else space

    def _where(self, i: int) -> str:
        return f"env {i} of {self.num_envs} ({self.id})"

    def _empty(self, fill=np.empty) -> Obs:
        return allocate(self.leaves, (self.num_envs,), fill)

    def reset(self, seed: int | None = None) -> Obs:
        seeds = [None] * self.num_envs if seed is None else [seed + i for i in range(self.num_envs)]
        obs, i = self._empty(), 0
        try:
            for i, (env, s) in enumerate(zip(self.envs, seeds)):
                put(obs, i, env.reset(seed=s)[0])
        except Exception as e:
            raise env_failure(self._where(i), "reset()", e) from e
        return obs

    def step(self, actions: np.ndarray) -> VecStep:
        n = self.num_envs
        obs, final_obs = self._empty(), self._empty(np.zeros)
        reward, terminated, truncated = np.empty(n), np.empty(n, bool), np.empty(n, bool)
        i = 0
        try:  # around the loop, not each step: free where nothing fails
            for i, env in enumerate(self.envs):
                returned = None  # not the env before's, if this one raises
                returned = env.step(actions[i])
                o, reward[i], terminated[i], truncated[i], _ = returned
                if terminated[i] or truncated[i]:
                    put(final_obs, i, o)
                    o = env.reset()[0]
                put(obs, i, o)
        except Exception as e:
            raise env_failure(self._where(i), "step()", e, returned) from e
        return VecStep(obs, reward, terminated, truncated, final_obs)

    def close(self) -> None:
        for env in self.envs:
            env.close()
