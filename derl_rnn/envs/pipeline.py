"""The envs as training sees them, the same above every backend (``EnvPipeline``).

A backend (``envs.backends``) returns its envs' own step. Above it, once for all backends, this
applies what the run adds to the env: the episode statistics (the env's own return and length,
whatever reward it trains on), the training reward (``--reward``), the masked entries
(``--mask-obs``) and the previous action and reward (``--obs-extras``), by the functions that
``envs.make.make_env`` wraps one env with for evaluation; and it checks every number the policy or
the statistics will read.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from derl_rnn.data.spaces import Obs, by_key, obs_parts
from derl_rnn.envs.backends.base import EnvError, VecEnv, VecStep
from derl_rnn.envs.make import observation_mask, training_space
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.envs.vec_env import make_backend
from derl_rnn.envs.wrappers import Extras, report_reward


class TrainingStep(NamedTuple):
    """One vector step as training sees it: the ``VecStep``'s fields in the run's terms, and the
    statistics of the episodes that ended on it."""

    obs: Obs  # (n, ...) next observations: a new episode's first where one ended
    reward: np.ndarray  # (n,) the training reward
    terminated: np.ndarray  # (n,) bool
    truncated: np.ndarray  # (n,) bool
    final_obs: Obs  # (n, ...) the last observation of an episode that ended here, else zeros
    episode_return: np.ndarray  # (n,) the env's own return of an episode that ended here, else 0
    episode_length: np.ndarray  # (n,) its length, else 0


class EnvPipeline:
    """``backend``'s envs with ``spec``'s training reward, mask and extras."""

    def __init__(self, backend: VecEnv, spec: EnvSpec):
        self.backend, self.env_id, self.num_envs = backend, spec.id, backend.num_envs
        space, self.single_action_space = backend.single_observation_space, backend.single_action_space
        self.single_observation_space = training_space(space, self.single_action_space, spec)
        self.keep = observation_mask(space.shape[0], spec.mask_obs) if spec.mask_obs else None
        self.q = spec.control_penalty if spec.reward == "cartpole-report" else None
        self.extras = Extras(space, self.single_action_space) if spec.obs_extras else None
        parts = by_key(obs_parts(self.single_observation_space))
        self.float_keys = [k for k, p in parts.items() if p.kind == "box"]  # what can be NaN
        self.ret, self.length = np.zeros(self.num_envs), np.zeros(self.num_envs, np.int64)

    def reset(self, seed: int | None = None) -> Obs:
        """Env i gets seed + i (None: each its own next episode)."""
        self.ret[:], self.length[:] = 0.0, 0
        n = self.num_envs
        none = np.zeros((n, *self.single_action_space.shape))  # the extras' "no action" at every env
        obs = self._view(self.backend.reset(seed), none, np.zeros(n), np.ones(n, bool))
        self._check_finite(obs, "observation from reset()", self.float_keys)
        return obs

    def step(self, actions: np.ndarray) -> TrainingStep:
        s: VecStep = self.backend.step(actions)
        done = s.terminated | s.truncated
        self.ret += s.reward
        self.length += 1
        ret, length = np.where(done, self.ret, 0.0), np.where(done, self.length, 0)
        self.ret[done], self.length[done] = 0.0, 0
        reward = s.reward if self.q is None else report_reward(s.terminated, actions, self.q)
        obs, final_obs = self._view(s.obs, actions, reward, done), self._view(s.final_obs, actions, reward, ~done)
        if self.extras is not None:  # no extras where no episode ended, as no observation
            for key in ("prev_action", "prev_reward"):
                final_obs[key][~done] = 0
        step = TrainingStep(obs, reward, s.terminated, s.truncated, final_obs, ret, length)
        self._check(step, done)
        return step

    def _view(self, obs: Obs, actions: np.ndarray, reward: np.ndarray, first: np.ndarray) -> Obs:
        """The observations as the policy sees them; ``first``: where each is an episode's first."""
        if self.keep is not None:
            obs = obs * self.keep
        return obs if self.extras is None else self.extras.add(obs, actions, reward, first)

    def _check(self, s: TrainingStep, done: np.ndarray) -> None:
        """Every number of the step that the runner reads, checked before the statistics or the
        policy see it: the observations, rewards, and where an episode ended its final observation
        (a truncated one's value is bootstrapped from it) and its return."""
        self._check_finite(s.obs, "observation", self.float_keys)
        self._check_finite(s.reward, "reward", [""])
        if done.any():
            self._check_finite(s.final_obs, "final observation of its ended episode", self.float_keys)
            self._check_finite(s.episode_return, "return of its ended episode", [""])

    def _check_finite(self, values: Obs, what: str, keys: list[str]) -> None:
        """An EnvError naming the env, ``what`` and the entry where one of the parts ``keys`` of the
        (N, ...) ``values`` ('' for an observation of one part or a plain array) is NaN or infinite."""
        for key in keys:
            part = values[key] if key else values
            bad = ~np.isfinite(part)
            if bad.any():
                env, *entry = (int(i) for i in np.argwhere(bad)[0])
                index = ", ".join(map(str, entry))
                where = ", ".join(filter(None, (f"part {key!r}" if key else "", f"entry {index}" if entry else "")))
                value = part[(env, *entry)]
                raise EnvError(
                    f"env {env} of {self.num_envs} ({self.env_id}) returned a non-finite {what} "
                    f"({value}{' at ' + where if where else ''})"
                )

    def close(self) -> None:
        self.backend.close()


def make_training_envs(spec: EnvSpec, num_envs: int) -> EnvPipeline:
    """``num_envs`` copies of ``spec``'s env as training sees them, stepped where ``spec.vec_env`` says."""
    return EnvPipeline(make_backend(spec, num_envs), spec)
