"""Which gymnasium spaces a policy can take, and the shape observations and actions have on the way.

An observation is one array (any single space) or a flat dict of arrays (a ``Dict`` or ``Tuple``
space, flattened by ``envs.wrappers.FlatObs`` into its leaves, keyed by their path: ``image``, ``0``,
``goal.pos``). Each leaf is an ``ObsPart`` of one kind:

- ``box``: a float ``Box`` of any rank, running-normalised, flattened before the cell;
- ``image``: a uint8 ``Box(0, 255)`` of rank 2 (a grayscale frame), 3 (one frame, channels last
  or first: ``channels_first``) or 4 (a stack of frames), stored as uint8, scaled to [0, 1] and
  passed through a CNN (``image_cnn``) as (height, width, channels), never normalised;
- ``discrete`` / ``multidiscrete``: integers, one-hot (concatenated one-hots) before the cell;
- ``multibinary``: 0/1 entries, as floats.

The whole path, from the env through the runner, the rollout and the update to the policy's
encoder, carries an observation in this form; ``map_obs`` applies a numpy function to each
leaf. ``space_to_dict`` and ``space_from_dict`` carry a run's spaces to its folder and back
(``run_folder.SPACES``). Nothing here imports TensorFlow: env worker processes use it too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

Obs = np.ndarray | dict[str, np.ndarray]


@dataclasses.dataclass(frozen=True)
class ObsPart:
    """One leaf of an observation as the policy reads it."""

    kind: str  # box, image, discrete, multidiscrete, multibinary
    shape: tuple[int, ...]  # one env's observation
    dtype: np.dtype  # as stored in the rollout (box: float32, after normalisation)
    sizes: tuple[int, ...] = ()  # discrete: (n,); multidiscrete: its nvec, flattened
    start: tuple[int, ...] = ()  # discrete / multidiscrete: the smallest value of each entry


def map_obs(fn: Callable[..., Any], *obs: Any) -> Any:
    """``fn`` applied leaf by leaf to observations of one structure (arrays or dicts of them)."""
    if isinstance(obs[0], dict):
        return {k: fn(*(o[k] for o in obs)) for k in obs[0]}
    return fn(*obs)


def by_key(parts: Any) -> dict[str, Any]:
    """A dict of parts as it is; a single part as {'': part}."""
    return parts if isinstance(parts, dict) else {"": parts}


def is_image(space: gym.Space) -> bool:
    """A uint8 Box(0, 255) of rank 2 to 4: pixels (or MiniGrid's cell codes) for a CNN. SB3 takes
    rank 3 only; a grayscale frame (rank 2) and a stack of frames (rank 4) are images here too."""
    return (
        isinstance(space, gym.spaces.Box)
        and space.dtype == np.uint8
        and len(space.shape) in (2, 3, 4)
        and bool(np.all(space.low == 0) and np.all(space.high == 255))
    )


def channels_first(frame: tuple[int, ...]) -> bool:
    """Whether a rank-3 frame is (channels, height, width). As SB3's ``is_image_space_channels_first``:
    when its first axis is the smallest, but only strictly so (a tie, as in MiniGrid's (3, 3, 3)
    view, is channels last); and never where the first two sides are both 7 to 16, or both 36 and
    more: those frames are read channels last, so that the runs trained on them keep the meaning
    of their CNN's weights."""
    a, b, c = frame
    read_channels_last = min(a, b) >= 7 and (max(a, b) <= 16 or min(a, b) >= 36)
    return a < min(b, c) and not read_channels_last


def image_axes(shape: tuple[int, ...]) -> tuple[int, ...]:
    """An image part's axes in the order height, width, then channels: a grayscale frame (H, W);
    one frame (H, W, C) or (C, H, W); a stack of them (N, *frame), as gymnasium's
    ``FrameStackObservation`` makes it, whose frames' channels then follow the stack's axis."""
    if len(shape) == 2:
        return (0, 1)
    lead = len(shape) - 3
    height = lead + (1 if channels_first(shape[lead:]) else 0)
    return (height, height + 1, *(i for i in range(len(shape)) if i not in (height, height + 1)))


def image_sides(shape: tuple[int, ...]) -> tuple[int, int, int]:
    """(height, width, channels) of an image part; the stack's frames and their channels are channels."""
    axes = image_axes(shape)
    return shape[axes[0]], shape[axes[1]], int(np.prod([shape[i] for i in axes[2:]], dtype=int))


def obs_part(space: gym.Space, where: str) -> ObsPart:
    if is_image(space):
        return ObsPart("image", space.shape, np.dtype(np.uint8))
    if isinstance(space, gym.spaces.Box):
        return ObsPart("box", space.shape, np.dtype(np.float32))
    if isinstance(space, gym.spaces.Discrete):
        return ObsPart("discrete", (), space.dtype, (int(space.n),), (int(space.start),))
    if isinstance(space, gym.spaces.MultiDiscrete):
        nvec, start = space.nvec.ravel(), np.broadcast_to(space.start, space.nvec.shape).ravel()
        return ObsPart("multidiscrete", space.shape, space.dtype, tuple(map(int, nvec)), tuple(map(int, start)))
    if isinstance(space, gym.spaces.MultiBinary):
        return ObsPart("multibinary", space.shape, space.dtype)
    raise ValueError(f"{where} is a {type(space).__name__} space, which no policy can encode")


def obs_parts(space: gym.Space) -> ObsPart | dict[str, ObsPart]:
    """The parts of an observation space as ``envs.make_env`` gives it (a leaf, or ``FlatObs``'s Dict)."""
    if isinstance(space, gym.spaces.Dict):
        return {key: obs_part(s, f"observation part {key!r}") for key, s in space.spaces.items()}
    return obs_part(space, "the observation")


def flat_leaves(space: gym.Space, prefix: str = "") -> dict[str, gym.Space]:
    """The leaves of nested Dict / Tuple spaces by path ('a.b', '0'), in tf.nest's sorted order."""
    if isinstance(space, (gym.spaces.Dict, gym.spaces.Tuple)):
        items = space.spaces.items() if isinstance(space, gym.spaces.Dict) else enumerate(space.spaces)
        leaves: dict[str, gym.Space] = {}
        for key, sub in items:
            leaves.update(flat_leaves(sub, f"{prefix}{key}."))
        return dict(sorted(leaves.items())) if not prefix else leaves
    return {prefix[:-1]: space}


def allocate(parts: Any, lead: tuple[int, ...], fill: Callable = np.zeros) -> Obs:
    """Arrays of shape ``lead + part.shape`` in ``part.dtype`` for each part: an ``ObsPart`` or a
    gymnasium space, or a dict of them."""
    return map_obs(lambda p: fill(lead + p.shape, p.dtype), parts)


def put(batch: Obs, i: int, obs: Any) -> None:
    """Write one env's observation into row ``i`` of a batch."""
    if isinstance(batch, dict):
        for k, a in batch.items():
            a[i] = obs[k]
    else:
        batch[i] = obs


def concat(batches: list[Obs]) -> Obs:
    return batches[0] if len(batches) == 1 else map_obs(lambda *a: np.concatenate(a), *batches)


def action_kind(space: gym.Space) -> str:
    """The distribution an action space gets; anything else is refused with one line."""
    if isinstance(space, gym.spaces.Discrete):
        return "discrete"
    if isinstance(space, gym.spaces.MultiDiscrete) and len(space.shape) == 1:
        return "multidiscrete"
    if isinstance(space, gym.spaces.MultiBinary) and len(space.shape) == 1:
        return "multibinary"
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return "box"
    shown = " ".join(str(space).split())  # numpy prints a 2-d array over lines
    shape = f" of shape {space.shape}" if space.shape else ""
    raise ValueError(
        f"action space {shown}{shape} is not supported; use a Discrete, a 1-d MultiDiscrete, a 1-d MultiBinary "
        "or a 1-d Box action space"
    )


def action_size(space: gym.Space) -> int:
    """Outputs of the policy's head: logits (summed over a MultiDiscrete's components), or the mean."""
    kind = action_kind(space)
    if kind == "discrete":
        return int(space.n)
    if kind == "multidiscrete":
        return int(space.nvec.sum())
    return int(space.shape[0])


@dataclasses.dataclass(frozen=True)
class EnvAction:
    """What makes the policy's action the env's, defined here once for the runner (numpy,
    ``to_env``) and the frozen policy (TensorFlow, ``frozen_policy.FrozenPolicy``): a Box's clipped
    to ``bounds``, an integer space's shifted by its ``start`` where that is not 0, else as it is."""

    bounds: tuple[np.ndarray, np.ndarray] | None = None
    start: np.ndarray | np.integer | None = None

    @classmethod
    def of(cls, space: gym.Space) -> EnvAction:
        kind = action_kind(space)
        if kind == "box":
            return cls(bounds=(space.low, space.high))
        start = getattr(space, "start", 0)
        return cls(start=start) if kind != "multibinary" and np.any(start) else cls()

    def apply(self, action: Any, clip_by_value: Callable = np.clip) -> Any:
        """A batch of the policy's actions -> what the env takes: in numpy or, given
        ``tf.clip_by_value``, in TensorFlow (where ``start`` takes the action's integer dtype)."""
        if self.bounds is not None:
            return clip_by_value(action, *self.bounds)
        return action if self.start is None else action + self.start


def to_env(space: gym.Space) -> Callable[[np.ndarray], np.ndarray]:
    """The policy's actions (a batch of numpy arrays) -> what the env takes (``EnvAction``)."""
    return EnvAction.of(space).apply


SPACE_TYPES = ("Box", "Discrete", "MultiDiscrete", "MultiBinary", "Dict", "Tuple")  # what space_to_dict writes


def space_to_dict(space: gym.Space) -> dict[str, Any]:
    """A space as JSON values that ``space_from_dict`` reads back equal, bounds, dtypes and the
    order of a Dict's keys included: the kinds above, and the Dict and Tuple that hold them.
    Gymnasium has no (de)serialiser of spaces (its ``to_jsonable`` converts samples). A bound
    that is one number throughout is written as that number."""
    if isinstance(space, gym.spaces.Box):
        low, high = (_bound(a) for a in (space.low, space.high))
        return {"type": "Box", "low": low, "high": high, "shape": list(space.shape), "dtype": space.dtype.name}
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start), "dtype": space.dtype.name}
    if isinstance(space, gym.spaces.MultiDiscrete):
        nvec, start = space.nvec.tolist(), space.start.tolist()
        return {"type": "MultiDiscrete", "nvec": nvec, "start": start, "dtype": space.dtype.name}
    if isinstance(space, gym.spaces.MultiBinary):
        return {"type": "MultiBinary", "n": space.n if isinstance(space.n, int) else list(space.n)}
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "spaces": [[key, space_to_dict(s)] for key, s in space.spaces.items()]}
    if isinstance(space, gym.spaces.Tuple):
        return {"type": "Tuple", "spaces": [space_to_dict(s) for s in space.spaces]}
    raise ValueError(f"a {type(space).__name__} space cannot be written; a run's spaces hold {', '.join(SPACE_TYPES)}")


def _bound(a: np.ndarray) -> Any:
    return a.flat[0].item() if a.size and np.all(a == a.flat[0]) else a.tolist()


def space_from_dict(values: dict[str, Any]) -> gym.Space:
    """The space ``space_to_dict`` wrote; a KeyError, TypeError or ValueError for anything else."""
    kind = values["type"]
    if kind == "Box":
        shape, dtype = tuple(values["shape"]), np.dtype(values["dtype"])
        low, high = (np.full(shape, values[k], dtype) for k in ("low", "high"))
        return gym.spaces.Box(low, high, shape, dtype)
    if kind == "Discrete":
        return gym.spaces.Discrete(values["n"], start=values["start"], dtype=np.dtype(values["dtype"]))
    if kind == "MultiDiscrete":
        return gym.spaces.MultiDiscrete(values["nvec"], dtype=np.dtype(values["dtype"]), start=values["start"])
    if kind == "MultiBinary":
        return gym.spaces.MultiBinary(values["n"])
    if kind == "Dict":  # a sequence of pairs keeps the keys' order (a mapping would be sorted)
        return gym.spaces.Dict([(key, space_from_dict(s)) for key, s in values["spaces"]])
    if kind == "Tuple":
        return gym.spaces.Tuple([space_from_dict(s) for s in values["spaces"]])
    raise ValueError(f"space type {kind!r} is unknown; a run's spaces hold {', '.join(SPACE_TYPES)}")
