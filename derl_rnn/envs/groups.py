"""The runner's envs as groups it sends actions to (``EnvGroups``), made from an ``EnvSpec``.

A vector step of N envs is the policy's act call and then the envs' step, and the two depend
on each other: the act needs the envs' observations, the envs need its actions. The envs are
one group in this process (``SerialEnvs``, or gymnasium's ``AsyncVectorEnv`` with
``--asynchronous``), stepped as soon as its actions are sent; or ``--env-workers`` groups,
each in a worker process (``envs.workers``); or EnvPool's C++ envs (``envs.envpool``); or one
batch of MuJoCo data (``envs.mujoco_batch``). Either
way a step comes back as a ``VecStep``, with the episode statistics and final observations
as plain arrays.
"""

from __future__ import annotations

from typing import Protocol

import gymnasium as gym
import numpy as np

from derl_rnn.envs.make import make_vec_env
from derl_rnn.envs.serial import SerialEnvs, VecStep
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.spaces import Obs


class EnvGroups(Protocol):
    """What the runner needs of its envs: ``groups`` are (first, end) env indices, stepped by
    ``send`` and collected by ``receive`` one group at a time."""

    num_envs: int
    groups: list[tuple[int, int]]
    single_observation_space: gym.Space
    single_action_space: gym.Space

    def reset(self, seed: int | None = None) -> Obs: ...

    def send(self, group: int, actions: np.ndarray) -> None: ...

    def receive(self, group: int) -> VecStep: ...

    def close(self) -> None: ...


class LocalEnvs:
    """A gymnasium vector env as one group in this process (``--asynchronous true``)."""

    def __init__(self, envs: gym.vector.VectorEnv):
        self.envs, self.num_envs = envs, envs.num_envs
        self.single_observation_space = envs.single_observation_space
        self.single_action_space = envs.single_action_space
        self.groups = [(0, self.num_envs)]

    def reset(self, seed: int | None = None) -> Obs:
        return self.envs.reset(seed=seed)[0]

    def send(self, group: int, actions: np.ndarray) -> None:
        self._stepped = VecStep.from_gymnasium(*self.envs.step(actions))

    def receive(self, group: int) -> VecStep:
        return self._stepped

    def close(self) -> None:
        self.envs.close()


def make_env_groups(spec: EnvSpec, num_envs: int) -> EnvGroups:
    """``num_envs`` copies of ``make_env(spec)``, stepped where ``spec`` says."""
    if spec.mujoco_batch:
        from derl_rnn.envs.mujoco_batch import MujocoBatchEnvs

        return MujocoBatchEnvs(spec, num_envs)
    if spec.envpool:
        from derl_rnn.envs.envpool import EnvPoolEnvs

        return EnvPoolEnvs(spec, num_envs)
    if spec.workers:
        from derl_rnn.envs.workers import WorkerEnvs

        return WorkerEnvs(num_envs, spec)
    if spec.asynchronous:
        return LocalEnvs(make_vec_env(spec, num_envs, asynchronous=True))
    return SerialEnvs(num_envs, spec)
