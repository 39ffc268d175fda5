"""A warm session: a later ``derl_rnn.train`` in the same process reuses an earlier run's compiled programs.

A run XLA-compiles its act step, its rollout loop and its update; for an LTC that is most of a short
run's time. TensorFlow keeps a compiled program with the ``tf.function`` that made it, and a new
policy is a new set of variables and new functions, traced and compiled again (XLA's persistent
cache does not help within a process: its keys differ between two policies of the same shapes). So
a ``WarmTrainer`` hands its compiled parts back here when it ends, and the next one whose settings
differ at most in what never reaches a program (``UNCOMPILED``: the seed, the budget, the folder)
takes them: the same variables and functions, given the weights, optimizer state and random streams
a fresh build of its own seed has. A run is the same numbers warm or cold.
"""

from __future__ import annotations

import collections
import dataclasses

import gymnasium as gym
import numpy as np

from derl_rnn.config import TrainConfig
from derl_rnn.policy import ActorCritic
from derl_rnn.trainer import Parts, Trainer

# the settings that no compiled program reads: runs that differ only in these share programs
UNCOMPILED = ("seed", "total_steps", "logdir", "run_name", "save_every", "keep_checkpoints", "preset")
KEEP = 2  # settings whose programs are kept at once; the least recently used go first


@dataclasses.dataclass
class Kept:
    """A run's compiled parts, and its optimizer's state as first built (a later run starts from it)."""

    parts: Parts
    optimizer_start: list[np.ndarray]

    def restart(self, weights: ActorCritic, seed: int) -> None:
        """Start over as a run of ``seed`` whose fresh policy is ``weights``."""
        for mine, theirs in zip(self.parts.policy.weights, weights.weights, strict=True):
            mine.assign(theirs)
        for v, start in zip(self.parts.alg.optimizer.variables, self.optimizer_start, strict=True):
            v.assign(start)
        self.parts.alg.restart()
        self.parts.generator.reset_from_seed(seed)


_kept: collections.OrderedDict[tuple, Kept] = collections.OrderedDict()


def key(cfg: TrainConfig) -> tuple:
    """What two runs must share to share programs: every setting but ``UNCOMPILED``."""
    fields = dataclasses.fields(cfg)
    return (type(cfg), *(repr(getattr(cfg, f.name)) for f in fields if f.name not in UNCOMPILED))


def take(cfg: TrainConfig) -> Kept | None:
    """The compiled parts kept for ``cfg``'s settings, if any; no one else gets them until they are kept again."""
    return _kept.pop(key(cfg), None)


def keep(cfg: TrainConfig, kept: Kept) -> None:
    _kept[key(cfg)] = kept
    while len(_kept) > KEEP:
        _kept.popitem(last=False)


def clear() -> None:
    """Forget every kept program: the next run compiles afresh."""
    _kept.clear()


class WarmTrainer(Trainer):
    """A Trainer that takes the parts kept for its settings, if any, and keeps its own when ``train``
    ends: its ``policy`` is then the next such Trainer's too."""

    def build_parts(
        self, policy: ActorCritic, spaces: tuple[gym.Space, gym.Space], actor: ActorCritic | None = None
    ) -> Parts:
        self.kept = take(self.cfg)
        if self.kept is None:
            parts = super().build_parts(policy, spaces, actor)
            self.kept = Kept(parts, [v.numpy() for v in parts.alg.optimizer.variables])
        else:
            self.kept.restart(policy, self.cfg.seed)
            self.kept.parts.runner.attach(self.envs, self.obs_norm, self.reward_scaler)
        return self.kept.parts

    def train(self) -> None:
        try:
            super().train()
        finally:  # for a later run of the same settings in this process
            keep(self.cfg, self.kept)
