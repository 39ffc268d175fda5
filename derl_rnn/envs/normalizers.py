"""The running statistics that normalise observations and rewards: checkpoint state of a run.

``ObsNormalizer`` and ``RewardScaler`` do what gymnasium's ``NormalizeObservation`` and
``NormalizeReward`` do, outside the envs, so that one set of statistics covers every env of
the runner (in subprocesses too) and travels with the checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from derl_rnn.data.spaces import Obs, ObsPart, by_key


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


def normalise(x: Any, mean: Any, std: Any, clip: float, clip_by_value: Callable = np.clip) -> Any:
    """A Box part's normalisation, clip((x - mean) / std, -clip, clip): in numpy for training
    (float64, with statistics just updated) and, given ``tf.clip_by_value``, in TensorFlow for the
    frozen step (``frozen_policy.FrozenPolicy``, float32 constants)."""
    return clip_by_value((x - mean) / std, -clip, clip)


class ObsNormalizer:
    """Running mean/std normalisation of the float ``box`` parts of an observation, whose statistics
    travel with the checkpoint; images and integer parts pass as they are. ``parts`` is
    ``spaces.obs_parts`` of the env's observation space."""

    def __init__(self, parts: ObsPart | dict[str, ObsPart], enabled: bool = True, clip: float = 10.0):
        self.enabled, self.clip = enabled, clip
        self.structured = isinstance(parts, dict)
        self.rms = {k: RunningMoments(p.shape) for k, p in by_key(parts).items() if p.kind == "box"}

    def __call__(self, obs: Obs, update: bool = False) -> Obs:
        if not self.structured:
            return self._box("", obs, update) if self.rms else obs
        return {k: self._box(k, v, update) if k in self.rms else v for k, v in obs.items()}

    def _box(self, key: str, obs: np.ndarray, update: bool) -> np.ndarray:
        if not self.enabled:
            return np.asarray(obs, dtype=np.float32)
        if update:
            self.rms[key].update(obs)
        return normalise(obs, *self.moments(key), self.clip).astype(np.float32)

    def moments(self, key: str = "") -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) with which an enabled normaliser maps the box part ``key`` ('' for an
        observation of one part) to clip((obs - mean) / std, -clip, clip)."""
        return self.rms[key].mean, np.sqrt(self.rms[key].var + 1e-8)

    def state(self) -> dict:
        """The statistics, keyed as an observation of one part always had them (mean, var, count),
        and for a dict observation prefixed by the part's key ('pos.mean')."""
        return {f"{k}.{n}" if k else n: v for k, rms in self.rms.items() for n, v in _rms_state(rms).items()}

    def load(self, state: dict) -> None:
        for k, rms in self.rms.items():
            _rms_load(rms, {n: state[f"{k}.{n}" if k else n] for n in ("mean", "var", "count")})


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
