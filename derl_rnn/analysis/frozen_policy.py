"""A trained policy as it acts outside training: mask -> normalise -> act -> clip, frozen.

An evaluation that forgets the observation normalisation, or sends an unclipped action to the
env, measures another policy than the one that was trained. ``FrozenPolicy`` is that act once,
in TensorFlow, with the checkpoint's running statistics as constants, for a batch of the env's
raw observations; the analysis ``Agent`` and the exported SavedModel both call it. What it does
to an observation and an action is the runner's, applied to tensors: the mask of
``envs.make.observation_mask``, ``envs.normalizers.normalise`` and ``spaces.EnvAction.apply``.
``load_policy`` reads a run folder into what it needs, the env's spaces from the folder too.
"""

from __future__ import annotations

from derl_rnn.system.quiet import import_tensorflow

import_tensorflow()  # a user's script may reach TensorFlow through load_policy: without its C++ start-up lines

import numpy as np
import tensorflow as tf

from derl_rnn.config import TrainConfig
from derl_rnn.data.spaces import EnvAction
from derl_rnn.envs.make import observation_mask
from derl_rnn.envs.normalizers import ObsNormalizer, normalise
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.policy import ActorCritic, build_policy
from derl_rnn.run_files import checkpoint, run_folder


def load_policy(run_dir: str, step: int | None = None) -> tuple[ActorCritic, ObsNormalizer, TrainConfig]:
    """A saved policy with its normalisation (the latest, or the one kept at ``step``), for evaluation
    without the trainer, and without the env (its spaces are the folder's): returns (policy, obs_normalizer, config)."""
    run_folder.require_run(run_dir)
    cfg = run_folder.read_config(run_dir)
    policy = build_policy(cfg, *run_folder.read_spaces(run_dir))
    _, groups = checkpoint.load(run_folder.checkpoint_path(run_dir, step), policy)
    obs_norm = ObsNormalizer(policy.parts, enabled=cfg.norm_obs)
    obs_norm.load(groups.get("obs_norm", {}))  # none saved: no Box part
    return policy, obs_norm, cfg


class FrozenPolicy:
    """The policy's act on the env's raw observations (an array, or a dict of them, batched):
    the run's masked entries zeroed, its Box parts normalised with the statistics frozen now,
    the deterministic action (the mean, or the argmax), clipped to a Box's bounds or shifted by
    an integer space's ``start``. With a ``generator`` the action is sampled instead."""

    def __init__(
        self,
        policy: ActorCritic,
        obs_norm: ObsNormalizer,
        spec: EnvSpec,
        generator: tf.random.Generator | None = None,
    ):
        self.policy, self.generator = policy, generator
        self.keep = observation_mask(policy.obs_dim, spec.mask_obs) if spec.mask_obs else None
        self.norm = {k: self._constants(obs_norm, k) for k in obs_norm.rms}
        self.clip = obs_norm.clip
        self.env_action = EnvAction.of(policy.action.space)

    @staticmethod
    def _constants(obs_norm: ObsNormalizer, key: str) -> tuple[np.ndarray, np.ndarray] | None:
        """float32 (mean, std) of part ``key``, or None where normalisation is off."""
        return tuple(m.astype(np.float32) for m in obs_norm.moments(key)) if obs_norm.enabled else None

    def observe(self, obs):
        """Raw observations -> what the policy reads."""
        if self.keep is not None:
            obs = tf.cast(obs, tf.float32) * self.keep
        if isinstance(obs, dict):
            return {k: self._normalise(k, v) for k, v in obs.items()}
        return self._normalise("", obs)

    def _normalise(self, key: str, x: tf.Tensor) -> tf.Tensor:
        if key not in self.norm:  # images and integer parts pass as they are
            return x
        if self.norm[key] is None:
            return tf.cast(x, tf.float32)
        return normalise(tf.cast(x, tf.float32), *self.norm[key], self.clip, tf.clip_by_value)

    def to_env(self, params: tf.Tensor) -> tf.Tensor:
        """Distribution parameters -> the action the env receives."""
        if self.generator is None:
            action = self.policy.mode(params)
        else:
            seed = tf.cast(self.generator.make_seeds(1)[:, 0], tf.int32)
            action = self.policy.dist(params).sample(seed=seed)
        return self.env_action.apply(action, tf.clip_by_value)

    def actor(self, obs, state: tf.Tensor) -> tuple[tf.Tensor, tf.Tensor]:
        """The actor alone, from its own state (B, actor.state_size) -> (action, next actor state)."""
        params, next_state = self.policy.actor_step(self.observe(obs), state)
        return self.to_env(params), next_state

    def __call__(self, obs, state: tf.Tensor) -> tuple[tf.Tensor, tf.Tensor, tf.Tensor]:
        """Actor and critic, from the whole inner state (B, S) -> (action, value, next state)."""
        params, value, next_state = self.policy.step(self.observe(obs), state)
        return self.to_env(params), value, next_state
