"""What PPO and REINFORCE share: each turns a ``Rollout`` into a ``SequenceBatch`` and updates on it.

``Algorithm`` builds the optimizer, gathers the batch, compiles the update once, and refuses a
non-finite update. A subclass says what it trains on (``targets``), how its compiled update is
built (``build_update``) and called (``run_update``), and which metrics it returns (``metrics``: the
compiled update returns them as a dict by these names, and the log keeps this order).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any

import keras
import numpy as np
import tensorflow as tf

from derl_rnn.config import TrainConfig
from derl_rnn.data.batches import Rollout, SequenceBatch
from derl_rnn.policy import ActorCritic


def masked_mean(x: tf.Tensor, mask: tf.Tensor) -> tf.Tensor:
    """Mean over real (unpadded) steps only."""
    return tf.reduce_sum(x * mask) / tf.maximum(tf.reduce_sum(mask), 1.0)


def check_shapes(mask: tf.Tensor, **tensors: tf.Tensor) -> None:
    """Every per-step tensor has the mask's (S, L) shape: an (S, L, 1) against an (S, L) would
    broadcast to (S, L, L) and give a wrong loss without an error."""
    for name, t in tensors.items():
        if t.shape.rank != mask.shape.rank or not t.shape.is_compatible_with(mask.shape):
            raise ValueError(f"{name} has shape {t.shape}, the mask {mask.shape}: per-step terms must match it")


def batch_signature(arrays: dict[str, np.ndarray]) -> dict[str, tf.TensorSpec]:
    """A free number of sequences, so a new rollout never retraces the update; the sequence
    length stays static, so XLA knows the trip count of the loop over it."""
    spec = lambda v: tf.TensorSpec((None,) + v.shape[1:], tf.as_dtype(v.dtype))  # noqa: E731
    return {k: tf.nest.map_structure(spec, v) for k, v in arrays.items()}


def policy_terms(policy: ActorCritic, batch: SequenceBatch) -> tuple[tf.Tensor, tf.Tensor, tf.Tensor]:
    """Log-prob of the taken actions, entropy and value along every sequence step."""
    params, values = policy.forward_sequences(batch.obs, batch.state, batch.restart)
    dist = policy.dist(params)
    return dist.log_prob(batch.action), dist.entropy(), values


def check_finite(metrics: dict[str, float], where: str) -> None:
    """Stop before non-finite weights can reach a checkpoint."""
    bad = [k for k, v in metrics.items() if not np.isfinite(v)]
    if bad:
        raise FloatingPointError(
            f"non-finite {', '.join(bad)} in {where}; the update was stopped and no checkpoint was written after it"
        )


class Algorithm(abc.ABC):
    """The shared half of an algorithm; see the module docstring for what a subclass adds."""

    name: str
    metrics: tuple[str, ...]
    collects_episodes = False  # True: each env plays one episode per update, from a fresh reset

    def __init__(self, policy: ActorCritic, cfg: TrainConfig):
        self.policy, self.cfg = policy, cfg
        self.optimizer = self.make_optimizer()
        self.optimizer.build(policy.trainable_variables)
        self._update: Callable | None = None

    @abc.abstractmethod
    def make_optimizer(self) -> keras.optimizers.Optimizer:
        """The optimizer, built by ``__init__`` over the policy's variables."""

    def restart(self) -> None:  # noqa: B027 (a hook: only PPO has something to forget)
        """Start a new run with the compiled update of this one (``derl_rnn.trainers.warm``): forget what the
        update's driver learned of this run's batches."""

    @abc.abstractmethod
    def targets(self, rollout: Rollout) -> dict[str, np.ndarray]:
        """(T, N) per-step training targets (returns, advantages, ...) of a rollout."""

    @abc.abstractmethod
    def build_update(self, arrays: dict[str, np.ndarray]) -> Callable:
        """The update as one tf.function over the batch's arrays (and what ``run_update`` adds) -> its
        metrics by name."""

    def run_update(
        self, update: Callable, batch: SequenceBatch, progress: float, rng: np.random.Generator
    ) -> dict[str, tf.Tensor]:
        """Run the compiled update on ``batch`` -> its metrics by name."""
        return update(batch.arrays())

    def diagnostics(self, batch: SequenceBatch) -> dict[str, float]:
        """Metrics computed outside the compiled update: how much of the returns' variance the
        collection-time values explain, where there is a critic."""
        if batch.value is None:
            return {}
        m = batch.mask > 0
        ret, val = batch.ret[m], batch.value[m]
        return {"explained_variance": float(1 - np.var(ret - val) / (np.var(ret) + 1e-8))}

    def prepare(self, rollout: Rollout) -> SequenceBatch:
        return SequenceBatch.gather(rollout, self.cfg.seq_len, **self.targets(rollout))

    def update(self, batch: SequenceBatch, progress: float, rng: np.random.Generator) -> dict[str, Any]:
        """One update on ``batch``; ``progress`` in [0, 1) is the share of training done."""
        if self._update is None:
            self._update = self.build_update(batch.arrays())
        values = self.run_update(self._update, batch, progress, rng)
        metrics = {name: float(values[name]) for name in self.metrics}
        check_finite(metrics, f"the {self.name} update")
        metrics.update(self.diagnostics(batch))
        metrics["lr"] = float(self.optimizer.learning_rate.numpy())
        return metrics
