"""Policy-gradient algorithms: each turns a rollout into a batch of masked sequences and updates."""
from __future__ import annotations

import numpy as np
import tensorflow as tf

from derl_rnn import trajectory
from derl_rnn.policy import ActorCritic


def masked_mean(x: tf.Tensor, mask: tf.Tensor) -> tf.Tensor:
    """Mean over real (unpadded) steps only."""
    return tf.reduce_sum(x * mask) / tf.maximum(tf.reduce_sum(mask), 1.0)


def successors(rollout: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(done, the value of every step's successor) that both returns estimators start from."""
    done = rollout["terminated"] | rollout["truncated"]
    return done, trajectory.next_values(rollout["value"], rollout["last_value"], done,
                                        rollout["truncated"], rollout["final_value"])


def to_sequences(rollout: dict[str, np.ndarray], per_step: dict[str, np.ndarray],
                 seq_len: int) -> dict[str, np.ndarray]:
    """Gather per-step arrays (T, N, ...) into (S, L, ...) sequences with their mask and first state."""
    idx, mask = trajectory.sequences(rollout["terminated"] | rollout["truncated"], rollout["valid"], seq_len)
    flat = lambda a: a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:])
    batch = {k: flat(v)[idx] for k, v in per_step.items()}
    batch["state0"] = flat(rollout["state"])[idx[:, 0]]
    batch["mask"] = mask.astype(np.float32)
    return batch


def batch_signature(batch: dict[str, np.ndarray]) -> dict[str, tf.TensorSpec]:
    """A free number of sequences, so a new rollout never retraces the update; the sequence
    length stays static, so XLA knows the trip count of the loop over it."""
    return {k: tf.TensorSpec((None,) + v.shape[1:], tf.as_dtype(v.dtype)) for k, v in batch.items()}


def policy_terms(policy: ActorCritic, batch: dict[str, tf.Tensor]) -> tuple[tf.Tensor, tf.Tensor, tf.Tensor]:
    """Log-prob of the taken actions, entropy and value along every sequence step."""
    params, values = policy.sequences(batch["obs"], batch["state0"])
    dist = policy.dist(params)
    return dist.log_prob(batch["action"]), dist.entropy(), values


def check_finite(metrics: dict[str, float], where: str) -> None:
    """Stop before non-finite weights can reach a checkpoint."""
    bad = [k for k, v in metrics.items() if not np.isfinite(v)]
    if bad:
        raise FloatingPointError(f"non-finite {', '.join(bad)} in {where}; the update was "
                                 "stopped and no checkpoint was written after it")
