"""Observation -> one feature vector per env step, the input of the actor's and the critic's core.

Each part of the observation (``spaces.ObsPart``) is encoded on its own and the results are
concatenated: a float Box flattened (already normalised in numpy), an image scaled to [0, 1]
and passed through a CNN that fits its size (``image_cnn``), a Discrete one-hot, a MultiDiscrete
as its concatenated one-hots, a MultiBinary as floats. A single 1-d Box passes through
untouched: it is already the feature vector. The layer is shared by the actor and the critic
(as SB3's on-policy feature extractor is), so both losses train the CNN.
"""

from __future__ import annotations

import keras
import numpy as np
import tensorflow as tf

from derl_rnn.data.spaces import ObsPart, by_key
from derl_rnn.nets.image_cnn import cnn_input, image_cnn


class ObsEncoder(keras.layers.Layer):
    """Encodes observations of leading shape (B,) or (B, L) into (B, F) or (B, L, F) features."""

    def __init__(self, parts: ObsPart | dict[str, ObsPart], **kwargs):
        super().__init__(**kwargs)
        self._parts = tuple(parts.items()) if isinstance(parts, dict) else parts  # untracked by Keras
        self.identity = not isinstance(parts, dict) and parts.kind == "box" and len(parts.shape) == 1
        images = {k: p for k, p in by_key(parts).items() if p.kind == "image"}
        self.cnns = {k: image_cnn(p.shape, f"{self.name}_{k or 'image'}") for k, p in images.items()}
        for k, layers in self.cnns.items():  # tracked, so their weights are the policy's (and checkpointed)
            setattr(self, f"cnn_{k.replace('.', '_') or 'image'}", layers)

    @property
    def parts(self) -> ObsPart | dict[str, ObsPart]:
        return dict(self._parts) if isinstance(self._parts, tuple) else self._parts

    @property
    def out_size(self) -> int:
        """Features per step."""
        probe = tf.nest.map_structure(lambda p: tf.zeros((1, *p.shape), p.dtype), self.parts)
        return int(self(probe).shape[-1])

    def _encode(self, key: str, part: ObsPart, x: tf.Tensor) -> tf.Tensor:
        """(N, *shape) -> (N, F)."""
        n = tf.shape(x)[0]
        if part.kind == "image":
            x = cnn_input(x, part.shape)
            for layer in self.cnns[key]:
                x = layer(x)
            return x
        if part.kind in ("discrete", "multidiscrete"):
            x = tf.reshape(tf.cast(x, tf.int32) - np.asarray(part.start, np.int32), (n, len(part.sizes)))
            return tf.concat([tf.one_hot(x[:, i], size) for i, size in enumerate(part.sizes)], axis=-1)
        return tf.reshape(tf.cast(x, tf.float32), (n, int(np.prod(part.shape, dtype=int))))

    def call(self, obs):
        if self.identity:
            return obs
        named, values = by_key(self.parts), by_key(obs)
        key = next(iter(named))
        first = values[key]
        lead = first.shape.rank - len(named[key].shape)  # 1: (B,), 2: (B, L)
        feats = []
        for key, part in named.items():
            x = values[key]
            feats.append(self._encode(key, part, tf.reshape(x, (-1, *part.shape))))  # (B * L, *shape)
        out = tf.concat(feats, axis=-1)
        size = out.shape[-1]
        out = tf.reshape(out, tf.concat([tf.shape(first)[:lead], [size]], 0))
        out.set_shape(first.shape[:lead].concatenate([size]))
        return out
