"""The gymnasium wrappers ``make_env`` puts around an env: the report's reward, a Dict or Tuple
observation flattened into its leaves, and the previous action and reward as extra parts (with
``report_reward`` and ``Extras``, which ``envs.pipeline`` applies to a vector of envs); and one for
``--env-wrappers``: MiniGrid with its three navigation actions, and its Memory task with the cue in
view at every start."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from derl_rnn.data.spaces import flat_leaves, map_obs, obs_part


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


def _flatten(obs: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obs, dict):
        items: Any = obs.items()
    elif isinstance(obs, tuple):
        items = enumerate(obs)
    else:
        return {prefix[:-1]: obs}
    out: dict[str, Any] = {}
    for key, sub in items:
        out.update(_flatten(sub, f"{prefix}{key}."))
    return out


class FlatObs(gym.ObservationWrapper):
    """A Dict or Tuple observation as a flat dict of its leaves (keyed by path), less ``drop``.
    A leaf that no policy can encode (gymnasium's ``Text``, MiniGrid's mission) is refused by
    name here, with the flag that leaves it out."""

    def __init__(self, env: gym.Env, drop: Sequence[str] = ()):
        super().__init__(env)
        leaves = flat_leaves(env.observation_space)
        unknown = [k for k in drop if k not in leaves]
        if unknown:
            raise ValueError(
                f"--drop-obs {unknown[0]!r} is not a part of the observation; its parts: {', '.join(leaves)}"
            )
        self.keys = [k for k in leaves if k not in drop]
        if not self.keys:
            raise ValueError(f"--drop-obs {','.join(drop)} leaves nothing of the observation")
        for key in self.keys:
            try:
                obs_part(leaves[key], f"observation part {key!r}")
            except ValueError as e:
                raise ValueError(f"{e}; leave it out with --drop-obs {','.join([*drop, key])}") from None
        self.observation_space = gym.spaces.Dict({k: leaves[k] for k in self.keys})

    def observation(self, observation: Any) -> dict[str, Any]:
        flat = _flatten(observation)
        return {k: flat[k] for k in self.keys}


class Extras:
    """The previous action and reward as parts of the observation (``--obs-extras``), as memory
    baselines commonly add them: ``prev_action`` (in the action space) and ``prev_reward`` (1-d
    float), beside the env's own parts (a Dict's, or ``obs``). At an episode's first step they hold
    no action (a Box's zeros, clipped to its bounds; an integer space's lowest value) and 0."""

    def __init__(self, space: gym.Space, action_space: gym.Space):
        self.structured = isinstance(space, gym.spaces.Dict)
        parts = dict(space.spaces) if self.structured else {"obs": space}
        clash = sorted({"prev_action", "prev_reward"} & set(parts))
        if clash:
            raise ValueError(f"--obs-extras adds the part {clash[0]!r}, which the observation already has")
        extras = {"prev_action": action_space, "prev_reward": gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)}
        self.observation_space = gym.spaces.Dict({**parts, **extras})
        box = isinstance(action_space, gym.spaces.Box)
        none = np.clip(0.0, action_space.low, action_space.high) if box else getattr(action_space, "start", 0)
        self.no_action = np.broadcast_to(none, action_space.shape).astype(action_space.dtype)

    def add(self, obs: Any, action: np.ndarray, reward: np.ndarray, first: np.ndarray) -> dict[str, Any]:
        """(n, ...) observations with the (n, ...) actions and (n,) rewards that led to them; where
        ``first`` (n,) is set the observation is an episode's first, which follows none."""
        n = len(first)
        parts = dict(obs) if self.structured else {"obs": obs}
        action = np.array(action, self.no_action.dtype).reshape(n, *self.no_action.shape)
        action[first] = self.no_action
        reward = np.where(first, 0.0, reward).astype(np.float32).reshape(n, 1)
        return {**parts, "prev_action": action, "prev_reward": reward}


class PreviousActionReward(gym.Wrapper):
    """``Extras`` for one env."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.extras = Extras(env.observation_space, env.action_space)
        self.observation_space = self.extras.observation_space

    def _with(self, obs: Any, action: Any, reward: float, first: bool) -> dict[str, Any]:
        one = map_obs(lambda x: np.asarray(x)[None], obs)
        added = self.extras.add(one, np.asarray(action)[None], np.array([reward]), np.array([first]))
        return {k: v[0] for k, v in added.items()}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._with(obs, self.extras.no_action, 0.0, True), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with(obs, action, reward, False), reward, terminated, truncated, info


class NavigationActions(gym.ActionWrapper):
    """MiniGrid with only its navigation actions, left, right and forward (its actions 0, 1 and 2),
    as recurrent PPO solved its Memory task with; its navigation tasks need none of the other four
    (pick up, drop, toggle, done), which only take an exploring policy's steps. For
    ``--env-wrappers '["derl_rnn.envs.wrappers:NavigationActions"]'``."""

    NAMES = ("left", "right", "forward")

    def __init__(self, env: gym.Env):
        super().__init__(env)
        actions = getattr(env.unwrapped, "actions", None)
        if [int(getattr(actions, name, -1)) for name in self.NAMES] != [0, 1, 2]:
            raise ValueError(
                f"it needs a MiniGrid env (actions 0-2 left, right, forward), not {type(env.unwrapped).__name__}"
            )
        self.action_space = gym.spaces.Discrete(len(self.NAMES))

    def action(self, action):
        return action  # 0, 1, 2 are MiniGrid's own left, right, forward


class MemoryCueInView(gym.Wrapper):
    """MiniGrid's Memory task with only the starts from which the agent sees the cue at reset (the
    hallway's first cell, x = 1): a diagnostic of memory without exploration. The agent still has to
    keep the cue to the split, but never has to turn back to find it. Each reset draws again from the
    env's own generator until the start is one of those. For ``--env-wrappers``, before the
    observation wrappers."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        if type(env.unwrapped).__name__ != "MemoryEnv":
            raise ValueError(f"it needs MiniGrid's Memory task (MemoryEnv), not {type(env.unwrapped).__name__}")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        while self.env.unwrapped.agent_pos[0] != 1:  # x = 1: the cue, at (1, height // 2 - 1), is in view
            obs, info = self.env.reset(options=options)
        return obs, info
