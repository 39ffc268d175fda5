"""A warm session: a later ``derl_rnn.train`` in the same process reuses an earlier run's compiled programs.

A run XLA-compiles its act step, its rollout loop and its update; for an LTC that is most of a short
run's time. TensorFlow keeps a compiled program with the ``tf.function`` that made it, and a new
policy is a new set of variables and new functions, traced and compiled again (XLA's persistent
cache does not help within a process: its keys differ between two policies of the same shapes). So
a ``Trainer`` hands its compiled parts back here when it ends, and the next ``Trainer`` whose
settings differ at most in what never reaches a program (``UNCOMPILED``: the seed, the budget, the
folder) takes them: the same variables and functions, given the weights, optimizer state and
random streams a fresh build of its own seed has. A run is the same numbers warm or cold.
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np
import tensorflow as tf

from derl_rnn.algs.algorithm import Algorithm
from derl_rnn.config import TrainConfig
from derl_rnn.overlap import Overlap
from derl_rnn.policy import ActorCritic
from derl_rnn.runner import Runner

# the settings that no compiled program reads: runs that differ only in these share programs
UNCOMPILED = ("seed", "total_steps", "logdir", "run_name", "save_every", "keep_checkpoints", "preset")
KEEP = 2  # settings whose programs are kept at once; the least recently used go first


@dataclasses.dataclass
class Compiled:
    """The parts of a run that hold compiled programs, and the optimizer's state as first built."""

    policy: ActorCritic
    alg: Algorithm
    generator: tf.random.Generator
    runner: Runner
    overlap: Overlap | None
    optimizer_start: list[np.ndarray] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.optimizer_start:
            self.optimizer_start = [v.numpy() for v in self.alg.optimizer.variables]

    def restart(self, weights: ActorCritic, seed: int) -> None:
        """Start over as a run of ``seed`` whose fresh policy is ``weights``."""
        for mine, theirs in zip(self.policy.weights, weights.weights, strict=True):
            mine.assign(theirs)
        for v, start in zip(self.alg.optimizer.variables, self.optimizer_start, strict=True):
            v.assign(start)
        self.alg.restart()
        self.generator.reset_from_seed(seed)


_kept: collections.OrderedDict[tuple, Compiled] = collections.OrderedDict()


def key(cfg: TrainConfig) -> tuple:
    """What two runs must share to share programs: every setting but ``UNCOMPILED``."""
    fields = dataclasses.fields(cfg)
    return (type(cfg), *(repr(getattr(cfg, f.name)) for f in fields if f.name not in UNCOMPILED))


def take(cfg: TrainConfig) -> Compiled | None:
    """The compiled parts kept for ``cfg``'s settings, if any; no one else gets them until they are kept again."""
    return _kept.pop(key(cfg), None)


def keep(cfg: TrainConfig, compiled: Compiled) -> None:
    _kept[key(cfg)] = compiled
    while len(_kept) > KEEP:
        _kept.popitem(last=False)


def clear() -> None:
    """Forget every kept program: the next run compiles afresh."""
    _kept.clear()
