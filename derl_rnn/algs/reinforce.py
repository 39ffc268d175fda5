"""Masked REINFORCE as in the blog: one episode per env per update, Monte-Carlo returns
standardised within each episode, sequence-masked loss, entropy bonus, per-tensor clipping."""

from __future__ import annotations

from collections.abc import Callable

import keras
import numpy as np
import tensorflow as tf

from derl_rnn import trajectory
from derl_rnn.algs import Algorithm, batch_signature, check_shapes, masked_mean, policy_terms
from derl_rnn.config import ReinforceConfig
from derl_rnn.data import Rollout, SequenceBatch


def reinforce_loss(
    logp: tf.Tensor, entropy: tf.Tensor, batch: SequenceBatch, ent_coef: float
) -> tuple[tf.Tensor, dict[str, tf.Tensor]]:
    m = batch.mask
    check_shapes(m, logp=logp, entropy=entropy, ret=batch.ret)
    policy_loss = -masked_mean(logp * batch.ret, m)
    ent = masked_mean(entropy, m)
    return policy_loss - ent_coef * ent, {"policy_loss": policy_loss, "entropy": ent}


class Reinforce(Algorithm):
    name = "REINFORCE"
    metrics = ("policy_loss", "entropy", "grad_norm")
    collects_episodes = True
    cfg: ReinforceConfig

    def make_optimizer(self) -> keras.optimizers.Optimizer:
        c = self.cfg
        return keras.optimizers.RMSprop(
            keras.optimizers.schedules.ExponentialDecay(c.lr, c.lr_decay_every, c.lr_decay, staircase=True),
            name="rmsprop",  # named: checkpoint keys
        )

    def targets(self, rollout: Rollout) -> dict[str, np.ndarray]:
        done = rollout.done
        rewards = rollout.reward * rollout.valid  # steps after an env's episode (or budget) ended count nothing
        ret = trajectory.discounted_returns(
            rewards, rollout.successor_values(), rollout.terminated.astype(np.float32), done, self.cfg.gamma
        )
        return {"ret": trajectory.standardize_per_episode(ret, trajectory.episode_ids(done), rollout.valid)}

    def compile(self, arrays: dict[str, np.ndarray]) -> Callable:
        c, policy, opt = self.cfg, self.policy, self.optimizer
        variables = policy.trainable_variables

        @tf.function(input_signature=[batch_signature(arrays)])
        def train(arrays):
            batch = SequenceBatch(**arrays)
            with tf.GradientTape() as tape:
                logp, entropy, _ = policy_terms(policy, batch)
                loss, stats = reinforce_loss(logp, entropy, batch, c.ent_coef)
            grads = tape.gradient(loss, variables)
            norm = tf.linalg.global_norm(grads)
            opt.apply([tf.clip_by_norm(g, c.clip_norm) for g in grads], variables)
            return tf.stack([stats["policy_loss"], stats["entropy"], norm])

        return train
