"""A saved policy acting in one env at a time, as it was trained, for every analysis to share.

``Agent`` carries the inner state from env step to env step and zeroes it at a new episode
(feeding the previous episode's state into a new one measures another policy); it acts with
the ``FrozenPolicy``, as the export does. ``rollout`` records what happens.
"""

from __future__ import annotations

from derl_rnn.system.quiet import import_tensorflow

import_tensorflow()  # scripts reach TensorFlow through this module: without its C++ start-up lines

import gymnasium as gym
import numpy as np
import tensorflow as tf

from derl_rnn.analysis.frozen_policy import FrozenPolicy, load_policy
from derl_rnn.config import TrainConfig
from derl_rnn.data.spaces import map_obs, obs_parts
from derl_rnn.envs.make import make_env
from derl_rnn.envs.normalizers import ObsNormalizer
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.policy import ActorCritic


class Agent:
    """A policy, its normalisation statistics and its config; acts in one env at a time."""

    def __init__(
        self, policy: ActorCritic, obs_norm: ObsNormalizer, cfg: TrainConfig, deterministic: bool = True, seed: int = 0
    ):
        self.policy, self.obs_norm, self.cfg = policy, obs_norm, cfg
        self.spec, self.action_space = EnvSpec.of(cfg), policy.action.space
        self.generator = tf.random.Generator.from_seed(seed)
        self._act = self._compiled(self.generator if not deterministic else None)
        self._probe = self._act if deterministic else self._compiled(None)
        self.state = policy.initial_state(1)

    def _compiled(self, generator: tf.random.Generator | None) -> tf.types.experimental.ConcreteFunction:
        frozen = FrozenPolicy(self.policy, self.obs_norm, self.spec, generator)
        signature = [self.policy.obs_spec(None), tf.TensorSpec((None, self.policy.state_size), tf.float32)]
        # calling the concrete function skips tf.function's dispatch
        return tf.function(frozen, input_signature=signature, autograph=False).get_concrete_function()

    @classmethod
    def load(cls, run_dir: str, deterministic: bool = True, seed: int = 0, step: int | None = None) -> Agent:
        """The latest policy of ``run_dir``, or the one kept at ``step`` (``--keep-checkpoints``).
        Raises ValueError (one line) when ``run_dir`` is not a run folder or has no such checkpoint."""
        return cls(*load_policy(run_dir, step), deterministic=deterministic, seed=seed)

    @property
    def actor_size(self) -> int:
        """Entries of the inner state that belong to the actor (the rest are the critic's)."""
        return self.policy.actor.state_size

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """The env as the run was trained on: same arguments, masking, parts and reward. The policy
        was built from the run's saved spaces, so an env that has changed since is a ValueError
        (one line), not a shape error inside TensorFlow."""
        env = make_env(self.spec, render_mode=render_mode)
        if obs_parts(env.observation_space) != self.policy.parts or env.action_space != self.action_space:
            env.close()
            shown = " ".join(f"{env.observation_space} and {env.action_space}".split())  # numpy prints over lines
            raise ValueError(
                f"{self.cfg.env!r} now gives the spaces {shown}, not those the run trained on; "
                "use the env it was trained on, or start a new run"
            )
        return env

    def reset(self, seed: int | None = None) -> None:
        """Zero inner state (a new episode); a seed also restarts the action sampling."""
        self.state = self.policy.initial_state(1)
        if seed is not None:
            self.generator.reset_from_seed(seed)

    def act(self, raw_obs) -> tuple[np.ndarray | int, float]:
        """One env step's decision on the observation the env gave (an array, or a dict of them)
        -> (the action the env receives, the critic's value)."""
        obs = map_obs(lambda o, p: np.asarray(o, p.dtype)[None], raw_obs, self.policy.parts)
        action, value, state = self._act(obs, self.state)
        self.state = state.numpy()
        action = action.numpy()[0]
        return (int(action) if self.policy.discrete else action), float(value.numpy()[0])

    def probe(self, raw_obs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deterministic response to a batch of raw observations (B, D) from inner states (B, S),
        masked as the env would -> (actions as the env receives them (B, A), values (B,), next
        inner states (B, S))."""
        action, value, next_state = self._probe(np.asarray(raw_obs, np.float32), tf.constant(state, tf.float32))
        action = action.numpy()
        return action.reshape(len(action), -1), value.numpy(), next_state.numpy()


def rollout(
    agent: Agent, env: gym.Env, steps: int, seed: int, until_end: bool = False, frames: bool = False
) -> dict[str, np.ndarray]:
    """``steps`` env steps from ``env.reset(seed=seed)``. An ended episode resets the env (unseeded,
    so the seed's stream continues) and the inner state; ``until_end`` stops there instead.
    -> obs (T, D) raw, action (T, A), state (T, S) going into each step, value, reward,
    terminated, truncated (T,), and frame (T, H, W, 3) with ``frames``."""
    keys = ("obs", "action", "state", "value", "reward", "terminated", "truncated")
    rec: dict[str, list] = {k: [] for k in keys + (("frame",) if frames else ())}
    obs, _ = env.reset(seed=seed)
    agent.reset(seed)
    for _ in range(steps):
        if frames:
            rec["frame"].append(env.render())
        state = agent.state[0]
        action, value = agent.act(obs)
        next_obs, reward, term, trunc, _ = env.step(action)
        for k, v in zip(keys, (obs, np.atleast_1d(action), state, value, reward, term, trunc)):
            rec[k].append(v)
        obs = next_obs
        if term or trunc:
            if until_end:
                break
            obs, _ = env.reset()
            agent.reset()
    return {k: np.asarray(v) for k, v in rec.items()}
