"""The ``mujoco`` backend: the MuJoCo cart-poles stepped as one batch, without gymnasium's Python.

Gymnasium steps each env through five wrappers and its own ``step`` in Python, which costs as
much as the simulation itself for the small models of the report. Here each env is an ``MjData``
of the env's own model, stepped with ``mj_step`` (the env's frame skip), and the observation,
reward, termination, time limit and reset of every env are what gymnasium's env computes, with
the same numbers bit for bit (``tests/test_envs.py``): the same reset noise from each env's own
``np_random`` (seeded as gymnasium seeds it), the same float64 observation, and ended envs
reset at once, as ``SerialEnvs`` does.

The envs it knows (``TASKS``) are those whose ``step`` it restates (``Task``); any other id is
refused. The numbers an env takes as arguments (the reset noise, the alive bonus) are read from
its constructor's signature and the arguments ``gym.make`` gave it, both public; those written
into gymnasium's ``step`` are restated here, and ``tests/test_envs.py`` fails if either changes.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import seeding

from derl_rnn.envs.backends.base import VecStep
from derl_rnn.envs.make import make_base_env
from derl_rnn.envs.spec import EnvSpec


@dataclasses.dataclass(frozen=True)
class Task:
    """What one gymnasium MuJoCo env computes around ``mj_step``: the observation of one ``MjData``,
    and the rewards and terminations of the batch's."""

    observe: Callable[[mujoco.MjData], np.ndarray]
    # every env's (reward, terminated) from its data and observation row, as arrays
    outcome: Callable[[list[mujoco.MjData], np.ndarray], tuple[np.ndarray, np.ndarray]]
    normal_qvel_noise: bool  # the reset's qvel noise: standard normal x scale, else uniform


def _pendulum(constants: dict[str, Any]) -> Task:
    """InvertedPendulum-v5: reward 1 while the pole is within 0.2 rad and the state finite. Its
    arithmetic has no rounding, so it is done for the whole batch at once."""

    def outcome(datas: list[mujoco.MjData], obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        terminated = ~np.isfinite(obs).all(axis=1) | (np.abs(obs[:, 1]) > 0.2)
        return (~terminated).astype(np.float64), terminated

    return Task(lambda d: np.concatenate([d.qpos, d.qvel]), outcome, False)


def _double_pendulum(constants: dict[str, Any]) -> Task:
    """InvertedDoublePendulum-v5: an alive bonus less the tip's distance and the links' speeds."""
    healthy = constants["healthy_reward"]

    def observe(d: mujoco.MjData) -> np.ndarray:
        return np.concatenate(
            [
                d.qpos[:1],
                np.sin(d.qpos[1:]),
                np.cos(d.qpos[1:]),
                np.clip(d.qvel, -10, 10),
                np.clip(d.qfrc_constraint, -10, 10)[:1],
            ]
        )

    def one(d: mujoco.MjData) -> tuple[float, bool]:
        x, _, y = d.site_xpos[0]
        terminated = bool(y <= 1)
        v1, v2 = d.qvel[1:3]
        dist_penalty = 0.01 * x**2 + (y - 2) ** 2
        vel_penalty = 1e-3 * v1**2 + 5e-3 * v2**2
        return float(healthy * int(not terminated) - dist_penalty - vel_penalty), terminated

    def outcome(datas: list[mujoco.MjData], obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # env by env: numpy's x**2 of a scalar rounds unlike that of an array, and gymnasium's is a scalar's
        reward, terminated = zip(*map(one, datas))
        return np.array(reward), np.array(terminated)

    return Task(observe, outcome, True)


TASKS = {"InvertedPendulum-v5": _pendulum, "InvertedDoublePendulum-v5": _double_pendulum}


def constructor_arguments(env: gym.Env) -> dict[str, Any]:
    """The keyword arguments ``env`` (made by ``gym.make``) was built with: its constructor's
    defaults, and over them what ``gym.make`` passed (the registration's and the run's)."""
    env_class = type(env.unwrapped)
    parameters = inspect.signature(env_class.__init__).parameters.values()
    defaults = {p.name: p.default for p in parameters if p.default is not inspect.Parameter.empty}
    return {**defaults, **env.spec.kwargs}


class MujocoBatchEnvs:
    """``num_envs`` copies of ``spec.id``'s model as one batch."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        if spec.id not in TASKS:
            raise ValueError(f"--vec-env mujoco steps {', '.join(TASKS)}; not {spec.id!r}: use --vec-env serial")
        probe = make_base_env(spec)  # the spaces and the checks of gymnasium's env, and its model
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        env = probe.unwrapped
        self.constants = constructor_arguments(probe)
        self.model, self.frame_skip, self.noise = env.model, env.frame_skip, self.constants["reset_noise_scale"]
        self.init_qpos, self.init_qvel = env.init_qpos, env.init_qvel
        self.max_steps = probe.spec.max_episode_steps
        self.task = TASKS[spec.id](self.constants)
        self.obs_size = probe.observation_space.shape[0]
        probe.close()
        self.num_envs = num_envs
        self.datas = [mujoco.MjData(self.model) for _ in range(num_envs)]
        self.rngs: list[np.random.Generator | None] = [None] * num_envs
        self.elapsed = np.zeros(num_envs, np.int64)

    def _reset(self, i: int, seed: int | None = None) -> np.ndarray:
        """Env ``i`` as gymnasium's ``reset(seed=seed)``: mj_resetData, then qpos and qvel noise."""
        if seed is not None or self.rngs[i] is None:
            self.rngs[i], _ = seeding.np_random(seed)
        d, rng = self.datas[i], self.rngs[i]
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = self.init_qpos + rng.uniform(size=self.model.nq, low=-self.noise, high=self.noise)
        if self.task.normal_qvel_noise:
            d.qvel[:] = self.init_qvel + rng.standard_normal(self.model.nv) * self.noise
        else:
            d.qvel[:] = self.init_qvel + rng.uniform(size=self.model.nv, low=-self.noise, high=self.noise)
        mujoco.mj_forward(self.model, d)
        self.elapsed[i] = 0
        return self.task.observe(d)

    def reset(self, seed: int | None = None) -> np.ndarray:
        return np.stack([self._reset(i, None if seed is None else seed + i) for i in range(self.num_envs)])

    def step(self, actions: np.ndarray) -> VecStep:
        model, skip, observe = self.model, self.frame_skip, self.task.observe
        obs = np.empty((self.num_envs, self.obs_size))
        for i, d in enumerate(self.datas):
            d.ctrl[:] = actions[i]
            mujoco.mj_step(model, d, nstep=skip)
            obs[i] = observe(d)
        reward, terminated = self.task.outcome(self.datas, obs)
        self.elapsed += 1
        truncated = self.elapsed >= self.max_steps
        final_obs = np.zeros_like(obs)
        for i in np.flatnonzero(terminated | truncated):
            final_obs[i] = obs[i]
            obs[i] = self._reset(i)
        return VecStep(obs, reward, terminated, truncated, final_obs)

    def close(self) -> None:
        self.datas = []
