"""Tiny envs with known dynamics, registered so that ``gym.make('tests.toy_envs:Countdown-v0')`` works."""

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


class Faulty(Countdown):
    """A user's env that goes wrong at its ``at``-th step (counted over its episodes): it raises,
    returns NaN in entry 1 of its observation, or an observation of 3 entries for its 2."""

    def __init__(self, fault: str = "raise", at: int = 100):
        super().__init__(length=10)
        self.fault, self.at, self.steps = fault, at, 0

    def step(self, action):
        self.steps += 1
        obs, reward, terminated, truncated, info = super().step(action)
        if self.steps >= self.at:
            if self.fault == "raise":
                raise RuntimeError("the simulator lost its connection")
            obs = np.array([obs[0], np.nan], np.float32) if self.fault == "nan" else np.zeros(3, np.float32)
        return obs, reward, terminated, truncated, info


gym.register("Faulty-v0", entry_point=Faulty)
