"""MuJoCo envs stepped as one batch, without gymnasium's Python around them: ``--mujoco-batch true``.

Gymnasium steps each env through five wrappers and its own ``step`` in Python, which costs as
much as the simulation itself for the small models of the report. Here each env is an ``MjData``
of the env's own model, stepped with ``mj_step`` (the env's frame skip), and the observation,
reward, termination, time limit and reset of every env are what gymnasium's env computes, with
the same numbers bit for bit (``tests/test_envs.py``): the same reset noise from each env's own
``np_random`` (seeded as gymnasium seeds it), the same float64 observation, the same episode
statistics, and ended envs reset at once, as ``SerialEnvs`` does.

The envs it knows (``TASKS``) are those whose ``step`` it restates; any other id is refused.
"""

from __future__ import annotations

import mujoco
import numpy as np
from gymnasium.utils import seeding

from derl_rnn.envs.make import make_env, observation_mask
from derl_rnn.envs.serial import VecStep
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.envs.wrappers import report_reward


def _pendulum_done(obs: np.ndarray) -> np.ndarray:
    """InvertedPendulum-v5: the pole past 0.2 rad, or the state not finite."""
    return ~np.isfinite(obs).all(axis=1) | (np.abs(obs[:, 1]) > 0.2)


TASKS = {"InvertedPendulum-v5": _pendulum_done}


class MujocoBatchEnvs:
    """``num_envs`` copies of ``spec.id``'s model as one group, stepped when its actions are sent."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        if spec.id not in TASKS:
            raise ValueError(f"--mujoco-batch true steps {', '.join(TASKS)}; not {spec.id!r}: use --mujoco-batch false")
        probe = make_env(spec)  # the spaces and the checks of gymnasium's env, and its model
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        env = probe.unwrapped
        self.model, self.frame_skip, self.noise = env.model, env.frame_skip, env._reset_noise_scale
        self.init_qpos, self.init_qvel = env.init_qpos, env.init_qvel
        self.max_steps = probe.spec.max_episode_steps
        self.terminated_at = TASKS[spec.id]
        probe.close()
        self.num_envs, self.groups = num_envs, [(0, num_envs)]
        self.datas = [mujoco.MjData(self.model) for _ in range(num_envs)]
        self.rngs: list[np.random.Generator | None] = [None] * num_envs
        self.keep = observation_mask(self.model.nq + self.model.nv, spec.mask_obs)
        self.q = spec.control_penalty if spec.reward == "cartpole-report" else None
        self.elapsed, self.ret = np.zeros(num_envs, np.int64), np.zeros(num_envs)

    def _reset(self, i: int, seed: int | None = None) -> np.ndarray:
        """Env ``i`` as gymnasium's ``reset(seed=seed)``: mj_resetData, then qpos and qvel noise."""
        if seed is not None or self.rngs[i] is None:
            self.rngs[i], _ = seeding.np_random(seed)
        d, rng = self.datas[i], self.rngs[i]
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = self.init_qpos + rng.uniform(size=self.model.nq, low=-self.noise, high=self.noise)
        d.qvel[:] = self.init_qvel + rng.uniform(size=self.model.nv, low=-self.noise, high=self.noise)
        mujoco.mj_forward(self.model, d)
        self.elapsed[i], self.ret[i] = 0, 0.0
        return np.concatenate([d.qpos, d.qvel])

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Env i gets seed + i (None: each its own next episode)."""
        obs = np.stack([self._reset(i, None if seed is None else seed + i) for i in range(self.num_envs)])
        return obs * self.keep

    def send(self, group: int, actions: np.ndarray) -> None:
        n, model, skip = self.num_envs, self.model, self.frame_skip
        obs = np.empty((n, model.nq + model.nv))
        for i, d in enumerate(self.datas):
            d.ctrl[:] = actions[i]
            mujoco.mj_step(model, d, nstep=skip)
            obs[i, : model.nq], obs[i, model.nq :] = d.qpos, d.qvel
        terminated = self.terminated_at(obs)
        env_reward = (~terminated).astype(np.float64)
        self.elapsed += 1
        self.ret += env_reward
        truncated = self.elapsed >= self.max_steps
        done = terminated | truncated
        final_obs = np.zeros_like(obs)
        ret, length = np.where(done, self.ret, 0.0), np.where(done, self.elapsed, 0)
        for i in np.flatnonzero(done):
            final_obs[i] = obs[i]
            obs[i] = self._reset(i)
        reward = env_reward if self.q is None else report_reward(terminated, actions, self.q)
        self._stepped = VecStep(obs * self.keep, reward, terminated, truncated, ret, length, final_obs * self.keep)

    def receive(self, group: int) -> VecStep:
        return self._stepped

    def close(self) -> None:
        self.datas = []
