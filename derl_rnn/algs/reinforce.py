"""Masked REINFORCE as in the blog: one episode per env per update, Monte-Carlo returns
standardised within each episode, sequence-masked loss, entropy bonus, per-tensor clipping."""
from __future__ import annotations

from types import SimpleNamespace

import keras
import numpy as np
import tensorflow as tf

from derl_rnn import trajectory
from derl_rnn.algs import batch_signature, check_finite, masked_mean, policy_terms, successors, to_sequences
from derl_rnn.policy import ActorCritic

METRICS = ("policy_loss", "entropy", "grad_norm")


def reinforce_loss(logp, entropy, batch, ent_coef: float) -> tuple[tf.Tensor, dict[str, tf.Tensor]]:
    m = batch["mask"]
    policy_loss = -masked_mean(logp * batch["ret"], m)
    ent = masked_mean(entropy, m)
    return policy_loss - ent_coef * ent, {"policy_loss": policy_loss, "entropy": ent}


class Reinforce:
    collects_episodes = True

    def __init__(self, policy: ActorCritic, cfg: SimpleNamespace):
        self.policy, self.cfg = policy, cfg
        lr = keras.optimizers.schedules.ExponentialDecay(cfg.lr, cfg.lr_decay_every, cfg.lr_decay,
                                                         staircase=True)
        self.optimizer = keras.optimizers.RMSprop(lr)
        self.optimizer.build(policy.trainable_variables)
        self._train = None

    def prepare(self, rollout: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        c = self.cfg
        done, nxt = successors(rollout)
        ret = trajectory.discounted_returns(rollout["reward"], nxt, rollout["terminated"].astype(np.float32),
                                            done, c.gamma)
        ret = trajectory.standardize_per_episode(ret, trajectory.episode_ids(done), rollout["valid"])
        return to_sequences(rollout, {"obs": rollout["obs"], "action": rollout["action"], "ret": ret},
                            c.seq_len)

    def update(self, batch: dict[str, np.ndarray], progress: float, rng: np.random.Generator) -> dict:
        if self._train is None:
            self._train = self._compile(batch)
        metrics = dict(zip(METRICS, map(float, self._train(batch).numpy())))
        check_finite(metrics, "the REINFORCE update")
        metrics["lr"] = float(self.optimizer.learning_rate.numpy())
        return metrics

    def _compile(self, batch: dict[str, np.ndarray]):
        c, policy, opt = self.cfg, self.policy, self.optimizer
        variables = policy.trainable_variables

        @tf.function(input_signature=[batch_signature(batch)])
        def train(batch):
            with tf.GradientTape() as tape:
                logp, entropy, _ = policy_terms(policy, batch)
                loss, stats = reinforce_loss(logp, entropy, batch, c.ent_coef)
            grads = tape.gradient(loss, variables)
            norm = tf.linalg.global_norm(grads)
            opt.apply([tf.clip_by_norm(g, c.clip_norm) for g in grads], variables)
            return tf.stack([stats["policy_loss"], stats["entropy"], norm])

        return train
