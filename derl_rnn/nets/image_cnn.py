"""An image part's CNN, for any side: the image as (height, width, channels), padded to fit its stack.

Small images (a side of at most 16, such as MiniGrid's views) get the 2x2 convolutions and the
max-pooling of MiniGrid's baselines (64 features from a 7x7 view); larger ones the Nature DQN's
strided stack. Each stack has a smallest side it can take (7 and 36), so a smaller side is
zero-padded up to it, evenly on both sides: MiniGrid's 3x3 and 5x5 views, sides 17 to 35, a
5x100 strip. Padding adds no weights and keeps every pixel; an image already channels last whose
sides fit passes through exactly the ops it always did, so those runs train to the same numbers.
"""

from __future__ import annotations

import keras
import tensorflow as tf

from derl_rnn.data.spaces import image_axes, image_sides

PIXEL_SCALE = 1 / 255  # uint8 images to [0, 1]
SMALL_UP_TO = 16  # the largest side the small stack is chosen for
SMALLEST_SIDE = {"small": 7, "nature": 36}  # below it a stack's output would be empty


def stack(shape: tuple[int, ...]) -> str:
    """'small' or 'nature': the CNN an image part of this shape gets."""
    height, width, _ = image_sides(shape)
    return "small" if max(height, width) <= SMALL_UP_TO else "nature"


def padding(shape: tuple[int, ...]) -> list[list[int]]:
    """[[top, bottom], [left, right]]: the zeros that bring each side up to its stack's smallest."""
    least = SMALLEST_SIDE[stack(shape)]
    extra = [max(0, least - side) for side in image_sides(shape)[:2]]
    return [[e // 2, e - e // 2] for e in extra]


def image_cnn(shape: tuple[int, ...], name: str) -> list[keras.layers.Layer]:
    """The layers after ``cnn_input``, named after ``name`` (their weights' checkpoint paths)."""
    conv = lambda filters, size, stride, i: keras.layers.Conv2D(  # noqa: E731
        filters, size, stride, activation="relu", name=f"{name}_conv{i}"
    )
    if stack(shape) == "small":
        pool, flat = keras.layers.MaxPooling2D(2, name=f"{name}_pool"), keras.layers.Flatten(name=f"{name}_flat")
        return [conv(16, 2, 1, 0), pool, conv(32, 2, 1, 1), conv(64, 2, 1, 2), flat]
    return [
        conv(32, 8, 4, 0),
        conv(64, 4, 2, 1),
        conv(64, 3, 1, 2),
        keras.layers.Flatten(name=f"{name}_flat"),
        keras.layers.Dense(256, activation="relu", name=f"{name}_dense"),
    ]


def cnn_input(x: tf.Tensor, shape: tuple[int, ...]) -> tf.Tensor:
    """(N, *shape) uint8 -> (N, height, width, channels) floats in [0, 1], padded for its stack."""
    axes = image_axes(shape)
    if axes != (0, 1, 2):  # reordered as uint8, a quarter of the bytes of floats
        x = tf.reshape(tf.transpose(x, (0, *(a + 1 for a in axes))), (-1, *image_sides(shape)))
    x = tf.cast(x, tf.float32) * PIXEL_SCALE
    pad = padding(shape)
    if any(map(any, pad)):
        x = tf.pad(x, [[0, 0], *pad, [0, 0]])
    return x
