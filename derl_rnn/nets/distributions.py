"""The action distribution of each action space, over the policy head's outputs (``params``).

- ``Discrete(n)``: a Categorical over n logits.
- ``MultiDiscrete(nvec)``: independent Categoricals, one per component, over sum(nvec) logits;
  components with fewer choices than the largest are padded with logits of -1e9, which have
  probability 0 (exactly, in float32) and add nothing to the entropy.
- ``MultiBinary(n)``: independent Bernoullis over n logits.
- ``Box`` (1-d): a diagonal Gaussian around the head's mean, with a learned, state-independent
  log standard deviation.

Log-probabilities and entropies are summed over the components (``tfd.Independent``).
"""

from __future__ import annotations

import gymnasium as gym
import tensorflow as tf
import tensorflow_probability as tfp

from derl_rnn.data.spaces import action_kind

tfd = tfp.distributions
PAD_LOGIT = -1e9


class ActionDistribution:
    """``dist(params, log_std)`` and the deterministic ``mode(params)`` of one action space."""

    def __init__(self, space: gym.Space):
        self.space, self.kind = space, action_kind(space)
        self.nvec = [int(n) for n in space.nvec] if self.kind == "multidiscrete" else []

    def _component_logits(self, params: tf.Tensor) -> tf.Tensor:
        """(..., sum(nvec)) -> (..., components, max(nvec)), padded with PAD_LOGIT."""
        width, rank = max(self.nvec), params.shape.rank
        chunks = tf.split(params, self.nvec, axis=-1)
        pads = [[[0, 0]] * (rank - 1) + [[0, width - n]] for n in self.nvec]
        padded = [tf.pad(c, pad, constant_values=PAD_LOGIT) for c, pad in zip(chunks, pads)]
        return tf.stack(padded, axis=-2)

    def dist(self, params: tf.Tensor, log_std: tf.Tensor | None = None) -> tfd.Distribution:
        if self.kind == "discrete":
            return tfd.Categorical(logits=params)
        if self.kind == "multidiscrete":
            return tfd.Independent(tfd.Categorical(logits=self._component_logits(params)), reinterpreted_batch_ndims=1)
        if self.kind == "multibinary":
            return tfd.Independent(tfd.Bernoulli(logits=params, dtype=tf.int32), reinterpreted_batch_ndims=1)
        return tfd.Independent(tfd.Normal(params, tf.exp(log_std)), reinterpreted_batch_ndims=1)

    def mode(self, params: tf.Tensor) -> tf.Tensor:
        """The deterministic action: the most likely choice of each component, or the Gaussian's mean."""
        if self.kind == "discrete":
            return tf.argmax(params, -1, output_type=tf.int32)
        if self.kind == "multidiscrete":
            return tf.argmax(self._component_logits(params), -1, output_type=tf.int32)
        if self.kind == "multibinary":
            return tf.cast(params > 0, tf.int32)
        return params
