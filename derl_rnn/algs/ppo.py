"""PPO-Clip over masked sequences: clipped surrogate and value loss, entropy bonus, GAE.

The whole update (epochs x minibatches) is one XLA-compiled call: shuffling whole
sequences happens in numpy, the loop over minibatches runs inside the graph. XLA
needs fixed shapes, so the minibatch size is rounded up (``round_up``) and filled
with an all-padding sequence, spread over the minibatches (at most about 1/4 of
each): a rollout with a few more or fewer sequences reuses the compiled update
instead of compiling a new one (20 s for a GRU at L = 8, more for the ODE cells).
"""
from __future__ import annotations

from types import SimpleNamespace

import keras
import numpy as np
import tensorflow as tf

from derl_rnn import trajectory
from derl_rnn.algs import batch_signature, check_finite, masked_mean, policy_terms, successors, to_sequences
from derl_rnn.policy import ActorCritic

METRICS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac", "grad_norm")


def ppo_loss(logp, entropy, values, batch, clip: float, vf_coef: float, ent_coef: float,
             clip_vloss: bool = True) -> tuple[tf.Tensor, dict[str, tf.Tensor]]:
    """The PPO-Clip loss on one minibatch; every mean (advantage normalisation too) over real steps."""
    m = batch["mask"]
    adv = batch["adv"]
    mean = masked_mean(adv, m)
    std = tf.sqrt(masked_mean(tf.square(adv - mean), m))
    adv = (adv - mean) / (std + 1e-8)
    log_ratio = logp - batch["logp"]
    ratio = tf.exp(log_ratio)
    surrogate = tf.minimum(ratio * adv, tf.clip_by_value(ratio, 1 - clip, 1 + clip) * adv)
    policy_loss = -masked_mean(surrogate, m)
    v_err = tf.square(values - batch["ret"])
    if clip_vloss:
        v_clipped = batch["value"] + tf.clip_by_value(values - batch["value"], -clip, clip)
        v_err = tf.maximum(v_err, tf.square(v_clipped - batch["ret"]))
    value_loss = 0.5 * masked_mean(v_err, m)
    ent = masked_mean(entropy, m)
    stats = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": ent,
             "approx_kl": masked_mean(ratio - 1.0 - log_ratio, m),
             "clip_frac": masked_mean(tf.cast(tf.abs(ratio - 1.0) > clip, tf.float32), m)}
    return policy_loss + vf_coef * value_loss - ent_coef * ent, stats


def round_up(n: int) -> int:
    """Round up to 3 significant bits, and to a multiple of 4 at least: at most 1/4 more, and
    a rollout whose sequence count drifts by a few tens of percent meets only 2-3 shapes."""
    step = 1 << max(2, n.bit_length() - 3)
    return -(-n // step) * step


def minibatch_indices(n: int, minibatches: int, epochs: int, rng: np.random.Generator) -> np.ndarray:
    """(epochs * minibatches, size) sequence indices: each epoch a fresh shuffle of whole sequences,
    filled up with index ``n`` (the padding sequence); minibatch k takes every minibatches-th
    entry of the shuffle, so the fill at its end is spread over the minibatches."""
    size = round_up(-(-n // minibatches))
    fill = np.full(size * minibatches - n, n)
    return np.concatenate([np.concatenate([rng.permutation(n), fill]).reshape(size, minibatches).T
                           for _ in range(epochs)]).astype(np.int32)


class PPO:
    collects_episodes = False

    def __init__(self, policy: ActorCritic, cfg: SimpleNamespace):
        self.policy, self.cfg = policy, cfg
        self.optimizer = keras.optimizers.Adam(cfg.lr, epsilon=cfg.adam_eps)
        self.optimizer.build(policy.trainable_variables)
        self._train = None

    def prepare(self, rollout: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        c = self.cfg
        done, nxt = successors(rollout)
        adv, ret = trajectory.gae(rollout["reward"], rollout["value"], nxt,
                                  rollout["terminated"].astype(np.float32), done.astype(np.float32),
                                  c.gamma, c.gae_lambda)
        per_step = {k: rollout[k] for k in ("obs", "action", "logp", "value")}
        return to_sequences(rollout, {**per_step, "adv": adv, "ret": ret}, c.seq_len)

    def update(self, batch: dict[str, np.ndarray], progress: float, rng: np.random.Generator) -> dict:
        """One PPO update; ``progress`` in [0, 1) anneals the learning rate linearly to 0."""
        c = self.cfg
        if c.anneal_lr:
            self.optimizer.learning_rate = c.lr * (1.0 - progress)
        if self._train is None:
            self._train = self._compile(batch)
        n = len(batch["mask"])
        perms = minibatch_indices(n, c.minibatches, c.epochs, rng)
        # the batch grows to minibatches x size too: XLA compiles for the shapes of all inputs
        fill = perms.shape[1] * c.minibatches - n
        padded = {k: np.concatenate([v, np.zeros((fill,) + v.shape[1:], v.dtype)]) for k, v in batch.items()}
        values = self._train(padded, perms).numpy()
        metrics = dict(zip(METRICS, map(float, values)))
        check_finite(metrics, "the PPO update")
        m = batch["mask"] > 0
        ret, val = batch["ret"][m], batch["value"][m]
        metrics["explained_variance"] = float(1 - np.var(ret - val) / (np.var(ret) + 1e-8))
        metrics["lr"] = float(self.optimizer.learning_rate.numpy())
        return metrics

    def _compile(self, batch: dict[str, np.ndarray]):
        c, policy, opt = self.cfg, self.policy, self.optimizer
        variables = policy.trainable_variables

        def step(mb):
            with tf.GradientTape() as tape:
                loss, stats = ppo_loss(*policy_terms(policy, mb), mb, c.clip, c.vf_coef,
                                       c.ent_coef, c.clip_vloss)
            grads, norm = tf.clip_by_global_norm(tape.gradient(loss, variables), c.max_grad_norm)
            opt.apply(grads, variables)
            return tf.stack([stats[name] for name in METRICS[:-1]] + [norm])

        @tf.function(input_signature=[batch_signature(batch), tf.TensorSpec((None, None), tf.int32)],
                     jit_compile=c.jit and policy.xla_differentiable)
        def train(batch, perms):
            total = tf.zeros(len(METRICS))
            for i in tf.range(tf.shape(perms)[0]):
                mb = {key: tf.gather(v, perms[i]) for key, v in batch.items()}
                # a minibatch of padding alone (fewer sequences than minibatches) must not step Adam
                total += tf.cond(tf.reduce_sum(mb["mask"]) > 0, lambda: step(mb),
                                 lambda: tf.zeros(len(METRICS)))
            return total / float(c.epochs * c.minibatches)

        return train
