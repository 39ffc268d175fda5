"""Images of every size and layout reach a CNN that fits them (``derl_rnn/nets/image_cnn.py``), and the
images that trained before the padding and the reordering existed take exactly the ops they took."""

import json

import gymnasium as gym
import numpy as np
import pytest

from derl_rnn.analysis.agent import Agent
from derl_rnn.data.spaces import ObsPart, image_sides, obs_part
from derl_rnn.nets.image_cnn import PIXEL_SCALE, padding, stack
from derl_rnn.nets.obs_encoder import ObsEncoder
from derl_rnn.trainer import Trainer
from tests.helpers import config
from tests.test_spaces import QUICK, TASKS, greedy_score

SIDES = range(1, 101)
EDGES = (1, 2, 4, 5, 6, 7, 16, 17, 35, 36, 100)  # where the stack or its padding changes


def encoder(shape: tuple[int, ...]) -> ObsEncoder:
    return ObsEncoder(ObsPart("image", shape, np.dtype(np.uint8)), name="enc")


def pixels(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (2, *shape), dtype=np.uint8)


@pytest.mark.slow
@pytest.mark.parametrize("layout, sides", [("last", SIDES), ("first", EDGES[2:]), ("gray", EDGES)])
def test_every_side_from_1_to_100_builds_and_encodes(layout, sides):
    for side in sides:
        shape = {"last": (side, side, 3), "first": (3, side, side), "gray": (side, side)}[layout]
        features = np.asarray(encoder(shape)(pixels(shape)))
        assert features.shape[0] == 2 and features.shape[1] > 0, (shape, features.shape)
        assert np.all(np.isfinite(features)), shape


@pytest.mark.parametrize("shape", [(1, 100), (100, 1), (5, 40, 3), (17, 35, 1)])
def test_uneven_sides_are_padded_each_to_the_stack_s_smallest(shape):
    height, width, _ = image_sides(shape)
    (top, bottom), (left, right) = padding(shape)
    least = 7 if stack(shape) == "small" else 36
    assert min(height + top + bottom, width + left + right) == least
    assert abs(top - bottom) <= 1 and abs(left - right) <= 1
    assert encoder(shape)(pixels(shape)).shape[0] == 2


@pytest.mark.parametrize(
    "shape, sides",
    [
        ((7, 7, 3), (7, 7, 3)),  # MiniGrid's view
        ((3, 3, 3), (3, 3, 3)),  # its 3x3 view: a tie, so channels last
        ((64, 64, 3), (64, 64, 3)),
        ((3, 64, 64), (64, 64, 3)),  # channels first, as SB3 decides it
        ((4, 84, 84), (84, 84, 4)),  # FrameStackObservation of grayscale frames
        ((84, 84), (84, 84, 1)),  # a grayscale frame
        ((4, 84, 84, 3), (84, 84, 12)),  # FrameStackObservation of RGB frames
        ((4, 3, 84, 84), (84, 84, 12)),  # ... of channels-first frames
        ((7, 10, 10), (7, 10, 10)),  # trained channels last before: stays so
        ((10, 3, 10), (10, 3, 10)),  # SB3 too reads a smallest middle axis channels last
    ],
)
def test_an_image_s_height_width_and_channels(shape, sides):
    assert image_sides(shape) == sides


@pytest.mark.parametrize(
    "shape, twin, order",
    [
        ((3, 64, 64), (64, 64, 3), (1, 2, 0)),
        ((4, 84, 84), (84, 84, 4), (1, 2, 0)),
        ((5, 5), (5, 5, 1), (0, 1)),
        ((4, 7, 7, 3), (7, 7, 12), (1, 2, 0, 3)),
        ((2, 3, 20, 20), (20, 20, 6), (2, 3, 0, 1)),
    ],
)
def test_a_reordered_image_encodes_as_its_channels_last_twin(shape, twin, order):
    ours, theirs = encoder(shape), encoder(twin)
    x = pixels(shape)
    ours(x[:1])
    theirs(np.zeros((1, *twin), np.uint8))
    theirs.set_weights(ours.get_weights())
    reordered = np.transpose(x, (0, *(a + 1 for a in order))).reshape(2, *twin)
    np.testing.assert_array_equal(ours(x), theirs(reordered))


@pytest.mark.parametrize("shape", [(7, 7, 3), (16, 9, 2), (36, 36, 3), (64, 64, 3), (84, 84, 4)])
def test_images_that_trained_before_take_the_same_ops(shape):
    """No reordering and no padding: the pixels scaled, then the stack's layers, bit for bit."""
    enc, x = encoder(shape), pixels(shape)
    features = enc(x)
    expected = x.astype(np.float32) * PIXEL_SCALE
    for layer in enc.cnns[""]:
        expected = layer(expected)
    np.testing.assert_array_equal(features, expected)
    assert padding(shape) == [[0, 0], [0, 0]]
    kinds = [type(layer).__name__ for layer in enc.cnns[""]]
    small = ["Conv2D", "MaxPooling2D", "Conv2D", "Conv2D", "Flatten"]
    assert kinds == (small if max(shape[:2]) <= 16 else ["Conv2D"] * 3 + ["Flatten", "Dense"])


@pytest.mark.parametrize("shape", [(84, 84), (4, 84, 84), (4, 84, 84, 3)])
def test_grayscale_frames_and_frame_stacks_are_images(shape):
    assert obs_part(gym.spaces.Box(0, 255, shape, np.uint8), "the observation").kind == "image"


def test_a_frame_stack_of_gymnasium_trains_through_the_cnn():
    env = gym.wrappers.FrameStackObservation(
        gym.wrappers.TransformObservation(
            gym.make("CartPole-v1"),
            lambda o: np.full((12, 12), 128, np.uint8),
            gym.spaces.Box(0, 255, (12, 12), np.uint8),
        ),
        4,
    )
    part = obs_part(env.observation_space, "the observation")
    assert (part.kind, part.shape, image_sides(part.shape)) == ("image", (4, 12, 12), (12, 12, 4))
    assert stack(part.shape) == "small"


class ChannelsFirst(gym.ObservationWrapper):
    """ImageQuadrant's (8, 8, 3) frame as (3, 8, 8)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(0, 255, (3, 8, 8), np.uint8)

    def observation(self, observation):
        return np.ascontiguousarray(np.transpose(observation, (2, 0, 1)))


class Gray(gym.ObservationWrapper):
    """ImageQuadrant's frame as one grayscale (8, 8)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(0, 255, (8, 8), np.uint8)

    def observation(self, observation):
        return observation.mean(axis=-1).astype(np.uint8)


class Coarse(gym.ObservationWrapper):
    """ImageQuadrant's frame at every second pixel: (4, 4, 3), below the small stack's side of 7."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(0, 255, (4, 4, 3), np.uint8)

    def observation(self, observation):
        return np.ascontiguousarray(observation[::2, ::2])


@pytest.mark.slow
@pytest.mark.parametrize(
    "wrapper",
    [
        "tests.test_images:ChannelsFirst",
        "tests.test_images:Gray",
        "tests.test_images:Coarse",
        {"gymnasium.wrappers:FrameStackObservation": {"stack_size": 2}},
    ],
)
def test_each_image_layout_learns_the_quadrant_task(tmp_path, wrapper):
    flags, steps = TASKS["image"]
    cfg = config(
        *QUICK,
        *flags,
        "--env-wrappers",
        json.dumps([wrapper]),
        "--total-steps",
        str(steps),
        *("--logdir", str(tmp_path), "--run-name", "r"),
    )
    Trainer(cfg, str(tmp_path / "r")).train()
    agent = Agent.load(str(tmp_path / "r"))
    assert agent.policy.obs_encoder.cnns  # read as an image, not as flattened floats
    assert greedy_score(agent) >= 0.9
