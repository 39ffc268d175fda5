"""The ``async`` backend: each env in a subprocess of its own, gymnasium's ``AsyncVectorEnv``.

It is for envs whose step is slow enough that stepping them on other cores pays for a round trip
through a pipe on every step; the envs are built in their subprocesses, so they need not pickle.
It gives the same numbers as ``serial``, bit for bit (``tests/test_runner.py``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, async_vector_env

from derl_rnn.envs.make import make_base_env
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.envs.vec_env import VecStep
from derl_rnn.spaces import Obs


def _worker(*args: Any) -> None:
    """Gymnasium's worker in a session of its own: a terminal's Ctrl-C, ``timeout`` and ``kill --
    -PGID`` signal the trainer's whole process group, and the trainer, which stops after its update
    with a checkpoint, needs its envs until then. It closes them, or they see it gone."""
    os.setsid()
    async_vector_env._async_worker(*args)


class SubprocessEnvs:
    """``num_envs`` copies of ``make_base_env(spec)``, each stepped in a subprocess."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        make: Callable[[], gym.Env] = lambda: make_base_env(spec)
        self.envs = gym.vector.AsyncVectorEnv([make] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP, worker=_worker)
        self.num_envs = num_envs
        self.single_observation_space = self.envs.single_observation_space
        self.single_action_space = self.envs.single_action_space

    def reset(self, seed: int | None = None) -> Obs:
        return self.envs.reset(seed=seed)[0]

    def step(self, actions: np.ndarray) -> VecStep:
        return VecStep.from_gymnasium(*self.envs.step(actions))

    def close(self) -> None:
        self.envs.close()
