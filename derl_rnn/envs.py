"""Gymnasium envs as the runner sees them: vectorised, optionally masked, re-rewarded and normalised.

Each sub-env is wrapped innermost in ``RecordEpisodeStatistics`` so the logged
episode length and return are always the env's own, whatever reward we train on.
Vector envs reset in SAME_STEP mode: every step's action is a real action, and the
final observation of an ended episode comes in ``info["final_obs"]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

REWARDS = ("env", "cartpole-report")


class CartpoleReportReward(gym.Wrapper):
    """The report's cart-pole reward: -2 on failure (termination), else 1 - q * u^2."""

    def __init__(self, env: gym.Env, q: float):
        super().__init__(env)
        self.q = q

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        reward = float(report_reward(np.array([terminated]), np.asarray(action)[None], self.q)[0])
        return obs, reward, terminated, truncated, info


def report_reward(terminated: np.ndarray, action: np.ndarray, q: float) -> np.ndarray:
    """The report's reward for a batch: (n,) terminations, (n, ...) actions as the envs received them."""
    u = np.asarray(action, dtype=np.float64).reshape(len(terminated), -1)
    return np.where(terminated, -2.0, 1.0 - q * np.sum(u * u, axis=1))


def observation_mask(dim: int, mask_obs: Sequence[int]) -> np.ndarray:
    """(dim,) ones with zeros at ``mask_obs``: the observation times it is what the policy sees."""
    bad = [i for i in mask_obs if not 0 <= i < dim]
    if bad:
        raise ValueError(f"--mask-obs index {bad[0]} is outside the observation (size {dim})")
    keep = np.ones(dim, dtype=np.float32)
    keep[list(mask_obs)] = 0.0
    return keep


def parse_mask(mask: str) -> list[int]:
    """'1,3' -> [1, 3]; '' -> []."""
    try:
        return [int(i) for i in mask.split(",") if i.strip()]
    except ValueError:
        raise ValueError(f"--mask-obs {mask!r} is not a comma-separated list of integers") from None


def make_env(
    env_id: str,
    mask_obs: Sequence[int] = (),
    reward: str = "env",
    control_penalty: float = 0.2,
    render_mode: str | None = None,
) -> gym.Env:
    """One wrapped env. Raises ValueError with a one-line message for bad ids or options."""
    try:
        env = gym.make(env_id, **({"render_mode": render_mode} if render_mode else {}))
    except (gym.error.Error, ModuleNotFoundError, ImportError) as e:
        raise ValueError(
            f"unknown env {env_id!r} ({e}); give a gymnasium id such as InvertedPendulum-v5 or 'module:EnvName-v0'"
        ) from None
    env = gym.wrappers.RecordEpisodeStatistics(env)
    if reward == "cartpole-report":
        env = CartpoleReportReward(env, control_penalty)
    elif reward != "env":
        raise ValueError(f"unknown reward {reward!r}; choose from {', '.join(REWARDS)}")
    if mask_obs:
        keep = observation_mask(env.observation_space.shape[0] if env.observation_space.shape else 0, mask_obs)
        env = gym.wrappers.TransformObservation(env, lambda o: o * keep, env.observation_space)
    return env


def make_vec_env(env_id: str, num_envs: int, asynchronous: bool = False, **env_kwargs) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``make_env(env_id, **env_kwargs)``, auto-reset on the same step."""
    make: Callable[[], gym.Env] = lambda: make_env(env_id, **env_kwargs)
    cls = gym.vector.AsyncVectorEnv if asynchronous else gym.vector.SyncVectorEnv
    return cls([make] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)


class RunningMoments:
    """The running mean and variance of a stream of batches: gymnasium's ``RunningMeanStd``, with
    the same float64 arithmetic bit for bit (``tests/test_envs.py``), but without the layers of
    ``np.mean`` and ``np.var`` around the sums, which cost most of its time; it runs twice per
    vector step."""

    def __init__(self, shape: tuple = ()):
        self.mean, self.var, self.count = np.zeros(shape), np.ones(shape), 1e-4

    def update(self, x: np.ndarray) -> None:
        n = x.shape[0]
        batch_mean = np.add.reduce(x, axis=0) / n
        centred = x - batch_mean
        batch_var = np.add.reduce(centred * centred, axis=0) / n
        delta, total = batch_mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + batch_var * n + np.square(delta) * self.count * n / total) / total
        self.count = total


class ObsNormalizer:
    """Running mean/std normalisation whose statistics travel with the checkpoint."""

    def __init__(self, shape: tuple, enabled: bool = True, clip: float = 10.0):
        self.enabled, self.clip = enabled, clip
        self.rms = RunningMoments(shape)

    def __call__(self, obs: np.ndarray, update: bool = False) -> np.ndarray:
        if not self.enabled:
            return np.asarray(obs, dtype=np.float32)
        if update:
            self.rms.update(obs)
        mean, std = self.moments()
        return np.clip((obs - mean) / std, -self.clip, self.clip).astype(np.float32)

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) with which an enabled normaliser maps obs to clip((obs - mean) / std, -clip, clip)."""
        return self.rms.mean, np.sqrt(self.rms.var + 1e-8)

    def state(self) -> dict:
        return _rms_state(self.rms)

    def load(self, state: dict) -> None:
        _rms_load(self.rms, state)


class RewardScaler:
    """Divides rewards by the running std of the discounted return (as gymnasium's NormalizeReward)."""

    def __init__(self, num_envs: int, gamma: float, enabled: bool = False):
        self.enabled, self.gamma = enabled, gamma
        self.rms = RunningMoments()
        self.ret = np.zeros(num_envs)

    def __call__(self, reward: np.ndarray, done: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return reward.astype(np.float32)
        self.ret = self.ret * self.gamma + reward
        self.rms.update(self.ret)
        self.ret[done] = 0.0
        return (reward / np.sqrt(self.rms.var + 1e-8)).astype(np.float32)

    def state(self) -> dict:
        return {**_rms_state(self.rms), "ret": self.ret}

    def load(self, state: dict) -> None:
        _rms_load(self.rms, state)
        self.ret = np.array(state["ret"])


def _rms_state(rms: RunningMoments) -> dict:
    return {"mean": rms.mean, "var": rms.var, "count": np.float64(rms.count)}


def _rms_load(rms: RunningMoments, state: dict) -> None:
    rms.mean, rms.var, rms.count = np.array(state["mean"]), np.array(state["var"]), float(state["count"])
