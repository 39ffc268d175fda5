"""Tiny envs with known dynamics, registered so that ``gym.make('tests.toy_envs:Countdown-v0')`` works."""

import os
import time

import gymnasium as gym
import numpy as np


class Countdown(gym.Env):
    """Terminates after ``length`` steps; obs = [steps left, 1]; reward 1 per step.
    With ``max_episode_steps`` below ``length`` every episode is truncated instead."""

    def __init__(self, length: int = 3, continuous: bool = False):
        self.length = length
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1, 1, (1,), np.float32) if continuous else gym.spaces.Discrete(2)

    def _obs(self):
        return np.array([self.left, 1.0], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.left = self.length
        return self._obs(), {}

    def step(self, action):
        self.left -= 1
        return self._obs(), 1.0, self.left == 0, False, {}


gym.register("Countdown-v0", entry_point=Countdown)
gym.register("CountdownTrunc-v0", entry_point=Countdown, kwargs={"length": 100}, max_episode_steps=4)
gym.register("CountdownBox-v0", entry_point=Countdown, kwargs={"continuous": True})


class _Multi(Countdown):
    """An action space no policy serves."""

    def __init__(self):
        super().__init__()
        self.action_space = gym.spaces.Tuple([gym.spaces.Discrete(2), gym.spaces.Discrete(2)])


gym.register("CountdownMulti-v0", entry_point=_Multi)


class _Grid(Countdown):
    """A 2-d MultiDiscrete action space, which no policy serves (numpy prints it over two lines)."""

    def __init__(self):
        super().__init__()
        self.action_space = gym.spaces.MultiDiscrete([[2, 3], [4, 5]])


gym.register("CountdownGrid-v0", entry_point=_Grid)


class Faulty(Countdown):
    """A user's env that goes wrong from its ``at``-th step on (counted over its episodes): it
    raises; returns NaN in entry 1 of its observation, an observation of 3 entries for its 2, a
    NaN reward, or a reward of shape (1,); or, on that step only, truncates its episode on a NaN
    observation (the vector env resets it, so the NaN is only in the final observation, which the
    critic bootstraps from); or ``die``: end the process it steps in. ``at=0`` with ``nan-reset``: an
    infinity in the first observation of every episode."""

    def __init__(self, fault: str = "raise", at: int = 100):
        super().__init__(length=10)
        self.fault, self.at, self.steps = fault, at, 0

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        if self.fault == "nan-reset" and self.steps >= self.at:
            obs[0] = np.inf
        return obs, info

    def step(self, action):
        self.steps += 1
        obs, reward, terminated, truncated, info = super().step(action)
        if self.steps >= self.at:
            if self.fault == "raise":
                raise RuntimeError("the simulator lost its connection")
            if self.fault == "nan":
                obs = np.array([obs[0], np.nan], np.float32)
            elif self.fault == "shape":
                obs = np.zeros(3, np.float32)
            elif self.fault == "nan-reward":
                reward = np.nan
            elif self.fault == "reward-shape":
                reward = np.array([reward])
            elif self.fault == "nan-final" and self.steps == self.at:
                obs, truncated = np.array([np.nan, 1.0], np.float32), True
            elif self.fault == "die":  # the process it steps in ends at once, as on a segfault
                os._exit(1)
        return obs, reward, terminated, truncated, info


gym.register("Faulty-v0", entry_point=Faulty)


class Growing(Countdown):
    """An env whose observation gains ``Growing.extra`` entries: a user's env changed between a run
    and its resume."""

    extra = 0

    def __init__(self):
        super().__init__()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2 + self.extra,), np.float32)

    def _obs(self):
        return np.concatenate([super()._obs(), np.zeros(self.extra, np.float32)])


gym.register("Growing-v0", entry_point=Growing)


class SlowStep(Countdown):
    """A pure-Python env whose step burns ``ms`` milliseconds of CPU: the kind of env that steps
    faster on other cores (``--vec-env async``) despite a pipe's round trip per step."""

    def __init__(self, ms: float = 1.0):
        super().__init__(length=200, continuous=True)
        self.seconds = ms / 1000

    def step(self, action):
        end = time.perf_counter() + self.seconds
        while time.perf_counter() < end:  # busy, not asleep: a slow env holds its core
            pass
        return super().step(action)


gym.register("SlowStep-v0", entry_point=SlowStep)
