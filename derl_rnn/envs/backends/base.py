"""The interface every vector-env backend has: ``reset(seed) -> obs`` and ``step(actions) -> VecStep``,
and the one-line errors of a user's env.

A backend steps ``num_envs`` copies of an env and resets an ended one at once (gymnasium's
SAME_STEP autoreset: every step's action is a real action), returning the final observation of
the episode that ended. It returns the env's own reward and observations; the training reward,
the masked entries, the observation checks and the episode statistics are applied above it, once
for every backend (``envs.pipeline``). Which backend steps a run is chosen in ``envs.vec_env``.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import gymnasium as gym
import numpy as np

from derl_rnn.data.spaces import Obs, map_obs, put


class EnvError(RuntimeError):
    """The user's env failed: it raised, or returned what does not fit (an observation of another
    shape than its space's, a reward that is not one number, a non-finite number). ``step`` is the
    run's env step it failed at, where the runner knows it."""

    step: int | None = None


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


def env_failure(where: str, call: str, e: Exception, returned: Any = None) -> EnvError:
    """What the env ``where`` names (e.g. "env 1 of 8 (CartPole-v1)") raising ``e`` in ``call`` is to
    the user: one line, and what it ``returned`` where that is what failed (not a numpy error about
    the array it went into)."""
    misfit = None if returned is None else misfit_step(returned)
    if misfit:
        return EnvError(f"{where} returned {misfit}")
    if isinstance(e, ValueError) and "broadcast" in str(e):  # putting it in the batch: the observation's shape
        return EnvError(f"{where} returned an observation that does not fit its space: {e}")
    return EnvError(f"{where} raised in {call}: {type(e).__name__}: {e}")


class VecStep(NamedTuple):
    """What ``n`` envs return for one step of theirs. An observation is (n, ...) arrays: one, or a
    dict of them for a Dict or Tuple space (``spaces``)."""

    obs: Obs  # (n, ...) next observations: a new episode's first where one ended
    reward: np.ndarray  # (n,) the env's own reward
    terminated: np.ndarray  # (n,) bool
    truncated: np.ndarray  # (n,) bool
    final_obs: Obs  # (n, ...) the last observation of an episode that ended here, else zeros

    @classmethod
    def from_gymnasium(cls, obs, reward, terminated, truncated, info: dict) -> VecStep:
        """A SAME_STEP-autoreset gymnasium vector env's step."""
        final_obs = map_obs(np.zeros_like, obs)
        for i in np.flatnonzero(terminated | truncated):
            put(final_obs, i, info["final_obs"][i])
        return cls(obs, reward, terminated, truncated, final_obs)


class VecEnv(Protocol):
    """A backend: ``num_envs`` envs of one observation and action space, stepped together."""

    num_envs: int
    single_observation_space: gym.Space
    single_action_space: gym.Space

    def reset(self, seed: int | None = None) -> Obs:
        """Env i gets seed + i (None: each its own next episode)."""
        ...

    def step(self, actions: np.ndarray) -> VecStep: ...

    def close(self) -> None: ...
