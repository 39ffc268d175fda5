"""Masked REINFORCE as in the blog: one episode per env per update, Monte-Carlo returns
standardised within each episode, sequence-masked loss, entropy bonus, per-tensor clipping.

With a ``--critic`` it is REINFORCE with a learned baseline: the policy is weighted by the
return minus the critic's value (standardised within each episode, as the returns are without
one), and the critic regresses the returns."""

from __future__ import annotations

from collections.abc import Callable

import keras
import numpy as np
import tensorflow as tf

from derl_rnn.algs.algorithm import Algorithm, batch_signature, check_shapes, masked_mean, policy_terms
from derl_rnn.config import ReinforceConfig
from derl_rnn.data import trajectory
from derl_rnn.data.batches import Rollout, SequenceBatch
from derl_rnn.policy import ActorCritic


def reinforce_loss(
    logp: tf.Tensor,
    entropy: tf.Tensor,
    values: tf.Tensor | None,
    batch: SequenceBatch,
    ent_coef: float,
    vf_coef: float = 0.0,
) -> tuple[tf.Tensor, dict[str, tf.Tensor]]:
    """The policy weighted by ``batch.adv``; with ``values`` (a critic) plus its squared error to ``batch.ret``."""
    m = batch.mask
    check_shapes(m, logp=logp, entropy=entropy, adv=batch.adv, **({} if values is None else {"values": values}))
    policy_loss = -masked_mean(logp * batch.adv, m)
    ent = masked_mean(entropy, m)
    stats = {"policy_loss": policy_loss, "entropy": ent}
    loss = policy_loss - ent_coef * ent
    if values is not None:
        stats["value_loss"] = 0.5 * masked_mean(tf.square(values - batch.ret), m)
        loss += vf_coef * stats["value_loss"]
    return loss, stats


class Reinforce(Algorithm):
    name = "REINFORCE"
    collects_episodes = True
    cfg: ReinforceConfig

    def __init__(self, policy: ActorCritic, cfg: ReinforceConfig):
        super().__init__(policy, cfg)
        self.metrics = ("policy_loss",) + ("value_loss",) * policy.has_critic + ("entropy", "grad_norm")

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
        baseline = rollout.value if self.policy.has_critic else 0.0  # the value is zeros without a critic
        adv = trajectory.standardize_per_episode(ret - baseline, trajectory.episode_ids(done), rollout.valid)
        return {"ret": ret, "adv": adv, **({"value": rollout.value} if self.policy.has_critic else {})}

    def build_update(self, arrays: dict[str, np.ndarray]) -> Callable:
        c, policy, opt = self.cfg, self.policy, self.optimizer
        variables = policy.trainable_variables

        @tf.function(input_signature=[batch_signature(arrays)])
        def update(arrays):
            batch = SequenceBatch(**arrays)
            with tf.GradientTape() as tape:
                logp, entropy, values = policy_terms(policy, batch)
                loss, stats = reinforce_loss(
                    logp, entropy, values if policy.has_critic else None, batch, c.ent_coef, c.vf_coef
                )
            grads = tape.gradient(loss, variables)
            norm = tf.linalg.global_norm(grads)
            opt.apply([tf.clip_by_norm(g, c.clip_norm) for g in grads], variables)
            return {**stats, "grad_norm": norm}

        return update
