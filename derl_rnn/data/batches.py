"""The data that flows between the stages: the runner's ``Rollout`` and the ``SequenceBatch`` an
algorithm trains on.

Runner -> ``Rollout`` (time-major (T, N) arrays of one collection) -> an algorithm computes
its returns and gathers a ``SequenceBatch`` ((S, L) sequences, masked, each with the
inner state it starts from) -> the compiled update.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Union

import numpy as np

from derl_rnn.data import trajectory
from derl_rnn.data.spaces import Obs, map_obs

if TYPE_CHECKING:
    import tensorflow as tf

# numpy arrays when gathered, tensors inside the compiled update
Array = Union[np.ndarray, "tf.Tensor"]
ObsArray = Array | dict[str, Array]
PER_ROLLOUT = {"per": "rollout"}  # a field's metadata: one value for the rollout, not one per step


@dataclasses.dataclass
class Rollout:
    """``T`` vector steps of ``N`` envs, as the runner collected them."""

    obs: Obs  # (T, N, ...) observations as the policy saw them (box parts normalised), or a dict of them
    state: np.ndarray  # (T, N, H) the policy's inner state going into each step (zeros at episode starts, but
    # with --reset-state false)
    action: np.ndarray  # (T, N) or (T, N, A), as sampled (not clipped)
    logp: np.ndarray  # (T, N) log-prob of the action
    value: np.ndarray  # (T, N) critic's value (zeros without a critic)
    reward: np.ndarray  # (T, N) the training reward, scaled
    terminated: np.ndarray  # (T, N) bool
    truncated: np.ndarray  # (T, N) bool: cut by a time limit
    final_value: np.ndarray  # (T, N) value of the final observation where truncated, else 0
    valid: np.ndarray  # (T, N) bool: false after an env's episode ended in one-episode-each collection
    # (N,) value of the observation after the last step
    last_value: np.ndarray = dataclasses.field(metadata=PER_ROLLOUT)
    # the episodes that ended: (the env's return, length)
    episodes: list[tuple[float, int]] = dataclasses.field(default_factory=list, metadata=PER_ROLLOUT)

    @classmethod
    def step_fields(cls) -> tuple[str, ...]:
        """The fields the runner writes at every step, (T, N, ...) each."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.metadata != PER_ROLLOUT)

    @property
    def done(self) -> np.ndarray:
        """(T, N): the episode ended at this step, by termination or truncation."""
        return self.terminated | self.truncated

    @property
    def steps(self) -> int:
        """Real env steps in the rollout."""
        return int(self.valid.sum())

    def successor_values(self) -> np.ndarray:
        """(T, N) value of each step's successor: the next stored value, or the final observation's
        when the episode was truncated (0 where it terminated)."""
        return trajectory.next_values(self.value, self.last_value, self.done, self.truncated, self.final_value)


@dataclasses.dataclass
class SequenceBatch:
    """``S`` windows of ``L`` steps of each env's stream (``trajectory.cut_sequences``), which may
    span episodes. The algorithm-specific targets are None where an algorithm does not use them."""

    obs: ObsArray  # (S, L, ...), or a dict of them
    action: Array  # (S, L) or (S, L, A)
    mask: Array  # (S, L) float: 1 on real steps, 0 on padding
    state: Array  # (S, L, H) the inner state stored at each step
    restart: Array  # (S, L) float: 1 where the training pass takes ``state`` (a window's or an episode's first step)
    ret: Array  # (S, L) return targets
    logp: Array | None = None  # (S, L) log-prob at collection (PPO)
    value: Array | None = None  # (S, L) value at collection (PPO; REINFORCE with a critic)
    adv: Array | None = None  # (S, L) what weighs each step's log-prob: advantages, standardised returns

    def __len__(self) -> int:
        return len(self.mask)

    def arrays(self) -> dict[str, ObsArray]:
        """The fields that are set, by name (what a compiled update takes)."""
        return {k: v for k, v in vars(self).items() if v is not None}

    @classmethod
    def gather(cls, rollout: Rollout, seq_len: int, **per_step: np.ndarray) -> SequenceBatch:
        """Gather (T, N, ...) per-step arrays (``obs``, ``action`` and ``state`` from the rollout,
        plus ``per_step``) into (S, L, ...) windows with their mask and restarts."""
        idx, mask, restart = trajectory.cut_sequences(rollout.done, rollout.valid, seq_len)
        flat = lambda a: a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:])  # noqa: E731
        gather = lambda a: flat(a)[idx]  # noqa: E731
        per_step = {"obs": rollout.obs, "action": rollout.action, "state": rollout.state, **per_step}
        arrays = {k: map_obs(gather, v) for k, v in per_step.items()}
        return cls(**arrays, mask=mask.astype(np.float32), restart=restart.astype(np.float32))
