"""PPO-Clip over masked sequences: clipped surrogate and value loss, entropy bonus, GAE.

The whole update (epochs x minibatches) is one XLA-compiled call: shuffling whole
sequences happens in numpy, the loop over minibatches runs inside the graph. XLA
needs fixed shapes, so the minibatch size is rounded up (``round_up``) and filled
with an all-padding sequence, spread over the minibatches (at most about 1/4 of
each): a rollout with a few more or fewer sequences reuses the compiled update
instead of paying for a new XLA compile, which is seconds to minutes for a recurrent policy.
A rollout with fewer sequences than one before it (the last one, cut short by the budget)
is filled up to the largest size compiled so far, for the same reason: padding is masked
out of every mean, so each minibatch still trains on the same real sequences.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import keras
import numpy as np
import tensorflow as tf

from derl_rnn.algs.algorithm import Algorithm, batch_signature, check_shapes, masked_mean, policy_terms
from derl_rnn.config import PPOConfig
from derl_rnn.data import trajectory
from derl_rnn.data.batches import Rollout, SequenceBatch
from derl_rnn.data.spaces import map_obs
from derl_rnn.policy import ActorCritic


def ppo_loss(
    logp: tf.Tensor,
    entropy: tf.Tensor,
    values: tf.Tensor,
    batch: SequenceBatch,
    clip: float,
    vf_coef: float,
    ent_coef: float,
    clip_vloss: bool = True,
) -> tuple[tf.Tensor, dict[str, tf.Tensor]]:
    """The PPO-Clip loss on one minibatch; every mean (advantage normalisation too) over real steps."""
    m = batch.mask
    check_shapes(
        m,
        logp=logp,
        entropy=entropy,
        values=values,
        adv=batch.adv,
        ret=batch.ret,
        old_logp=batch.logp,
        old_value=batch.value,
    )
    adv = batch.adv
    mean = masked_mean(adv, m)
    std = tf.sqrt(masked_mean(tf.square(adv - mean), m))
    adv = (adv - mean) / (std + 1e-8)
    log_ratio = logp - batch.logp
    ratio = tf.exp(log_ratio)
    surrogate = tf.minimum(ratio * adv, tf.clip_by_value(ratio, 1 - clip, 1 + clip) * adv)
    policy_loss = -masked_mean(surrogate, m)
    v_err = tf.square(values - batch.ret)
    if clip_vloss:
        v_clipped = batch.value + tf.clip_by_value(values - batch.value, -clip, clip)
        v_err = tf.maximum(v_err, tf.square(v_clipped - batch.ret))
    value_loss = 0.5 * masked_mean(v_err, m)
    ent = masked_mean(entropy, m)
    stats = {
        "policy_loss": policy_loss,
        "value_loss": value_loss,
        "entropy": ent,
        "approx_kl": masked_mean(ratio - 1.0 - log_ratio, m),
        "clip_frac": masked_mean(tf.cast(tf.abs(ratio - 1.0) > clip, tf.float32), m),
    }
    return policy_loss + vf_coef * value_loss - ent_coef * ent, stats


def round_up(n: int) -> int:
    """Round up to 3 significant bits: at most 1/4 more, and a rollout with a few more or fewer
    sequences (the last one, cut short by the budget) meets only 2-3 shapes."""
    step = 1 << max(0, n.bit_length() - 3)
    return -(-n // step) * step


def minibatch_size(n: int, minibatches: int) -> int:
    """Sequences per minibatch for ``n`` sequences, rounded up."""
    return round_up(-(-n // minibatches))


def minibatch_indices(n: int, minibatches: int, epochs: int, rng: np.random.Generator, size: int) -> np.ndarray:
    """(epochs * minibatches, size) sequence indices: each epoch a fresh shuffle of whole sequences,
    filled up with index ``n`` (the padding sequence); minibatch k takes every minibatches-th
    entry of the shuffle, so the fill at its end is spread over the minibatches, and a larger
    ``size`` adds fill only (the same real sequences in each minibatch)."""
    fill = np.full(size * minibatches - n, n)
    return np.concatenate(
        [np.concatenate([rng.permutation(n), fill]).reshape(size, minibatches).T for _ in range(epochs)]
    ).astype(np.int32)


class PPO(Algorithm):
    name = "PPO"
    metrics = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac", "grad_norm")
    cfg: PPOConfig

    def __init__(self, policy: ActorCritic, cfg: PPOConfig):
        super().__init__(policy, cfg)
        self.size = 0  # the largest minibatch size compiled so far

    def restart(self) -> None:
        self.size = 0

    def make_optimizer(self) -> keras.optimizers.Optimizer:
        return keras.optimizers.Adam(self.cfg.lr, epsilon=self.cfg.adam_eps, name="adam")  # named: checkpoint keys

    def targets(self, rollout: Rollout) -> dict[str, np.ndarray]:
        adv, ret = trajectory.gae(
            rollout.reward,
            rollout.value,
            rollout.successor_values(),
            rollout.terminated.astype(np.float32),
            rollout.done.astype(np.float32),
            self.cfg.gamma,
            self.cfg.gae_lambda,
        )
        return {"logp": rollout.logp, "value": rollout.value, "adv": adv, "ret": ret}

    def run_update(
        self, update: Callable, batch: SequenceBatch, progress: float, rng: np.random.Generator
    ) -> dict[str, tf.Tensor]:
        """Anneal the learning rate, shuffle, and pad the batch to the minibatches' rounded-up size."""
        c = self.cfg
        if c.anneal_lr:
            self.optimizer.learning_rate = c.lr * (1.0 - progress)
        n = len(batch)
        self.size = max(self.size, minibatch_size(n, c.minibatches))
        perms = minibatch_indices(n, c.minibatches, c.epochs, rng, self.size)
        perms = perms[(perms < n).any(axis=1)]  # a minibatch of padding alone (n < minibatches) would still step Adam
        # the batch grows to minibatches x size too: XLA compiles for the shapes of all inputs
        fill = perms.shape[1] * c.minibatches - n
        pad = lambda v: np.concatenate([v, np.zeros((fill,) + v.shape[1:], v.dtype)])  # noqa: E731
        padded = {k: map_obs(pad, v) for k, v in batch.arrays().items()}
        return update(padded, perms)

    def build_update(self, arrays: dict[str, np.ndarray]) -> Callable:
        c, policy, opt = self.cfg, self.policy, self.optimizer
        variables = policy.trainable_variables

        def step(mb: SequenceBatch) -> dict[str, tf.Tensor]:
            with tf.GradientTape() as tape:
                loss, stats = ppo_loss(*policy_terms(policy, mb), mb, c.clip, c.vf_coef, c.ent_coef, c.clip_vloss)
            grads, norm = tf.clip_by_global_norm(tape.gradient(loss, variables), c.max_grad_norm)
            opt.apply(grads, variables)
            return {**stats, "grad_norm": norm}

        @tf.function(
            input_signature=[batch_signature(arrays), tf.TensorSpec((None, None), tf.int32)],
            jit_compile=c.jit and policy.xla_update,
        )
        def update(arrays, perms):
            total = {name: tf.zeros(()) for name in self.metrics}
            for i in tf.range(tf.shape(perms)[0]):
                gather = functools.partial(tf.gather, indices=perms[i])
                out = step(SequenceBatch(**tf.nest.map_structure(gather, arrays)))
                total = {name: total[name] + out[name] for name in self.metrics}
            return {name: v / tf.cast(tf.shape(perms)[0], tf.float32) for name, v in total.items()}

        return update
