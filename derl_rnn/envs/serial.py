"""``SerialEnvs``: the ``serial`` backend, N envs stepped one after another in this process.

It is what gymnasium's ``SyncVectorEnv`` does in SAME_STEP autoreset mode (env i
seeded with seed + i, an ended env reset at once, its last observation kept), with the same
numbers bit for bit (``tests/test_envs.py``), but it writes each step straight into the
arrays of a ``VecStep``. ``SyncVectorEnv`` merges every env's info dict into batched ones and
copies its outputs, and the final observations would then be taken out of those dicts again;
that bookkeeping is a large share of the envs' step.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from derl_rnn.envs.make import make_base_env
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.envs.vec_env import EnvError, VecStep
from derl_rnn.spaces import Obs, allocate, put


def misfit_step(returned: Any) -> str | None:
    """What in an env's ``step()`` result is not gymnasium's (obs, reward, terminated, truncated,
    info), with a number and two flags, in the user's terms; None where it all fits."""
    if not isinstance(returned, tuple) or len(returned) != 5:
        what = f"{len(returned)} values" if isinstance(returned, tuple) else f"a {type(returned).__name__}"
        return f"{what} from step(), not gymnasium's 5 (obs, reward, terminated, truncated, info)"
    for name, value, due in zip(("reward", "terminated", "truncated"), returned[1:4], ("number", "bool", "bool")):
        if np.ndim(value) != 0:
            return f"a {name} of shape {np.shape(value)} ({type(value).__name__}) from step(), not one {due}"
    return None


class SerialEnvs:
    """``num_envs`` copies of ``make_base_env(spec)``, stepped in a loop."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        self.envs = [make_base_env(spec) for _ in range(num_envs)]
        self.id, self.num_envs = spec.id, num_envs
        self.single_observation_space = space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        # in the dtypes the env gives (a Box's own), for the normaliser to convert
        self.leaves = space.spaces if isinstance(space, gym.spaces.Dict) else space

    def _empty(self, fill=np.empty) -> Obs:
        return allocate(self.leaves, (self.num_envs,), fill)

    def reset(self, seed: int | None = None) -> Obs:
        seeds = [None] * self.num_envs if seed is None else [seed + i for i in range(self.num_envs)]
        obs, i = self._empty(), 0
        try:
            for i, (env, s) in enumerate(zip(self.envs, seeds)):
                put(obs, i, env.reset(seed=s)[0])
        except Exception as e:
            raise self._failed(i, "reset()", e) from e
        return obs

    def _failed(self, i: int, call: str, e: Exception, returned: Any = None) -> EnvError:
        """What env ``i`` raising ``e`` in ``call`` is to the user: one line naming the env, and what
        it ``returned`` where that is what failed (not a numpy error about the array it went into)."""
        where = f"env {i} of {self.num_envs} ({self.id})"
        misfit = None if returned is None else misfit_step(returned)
        if misfit:
            return EnvError(f"{where} returned {misfit}")
        if isinstance(e, ValueError) and "broadcast" in str(e):  # from put: the observation's shape
            return EnvError(f"{where} returned an observation that does not fit its space: {e}")
        return EnvError(f"{where} raised in {call}: {type(e).__name__}: {e}")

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
            raise self._failed(i, "step()", e, returned) from e
        return VecStep(obs, reward, terminated, truncated, final_obs)

    def close(self) -> None:
        for env in self.envs:
            env.close()
