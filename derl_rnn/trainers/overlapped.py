"""``--overlap``: the learner updates on rollout k while the actor collects rollout k+1 with the
weights from before that update, a policy lag of exactly one update.

Both sides are threads of this process. The update is one compiled TensorFlow call, which lets go
of Python's lock while it computes; the rollout is one compiled loop that takes the lock only for
the envs' step. So on two cores each side gets one. Each side owns everything it touches: the
actor its copy of the weights (``actor``, refreshed from the learner's before every update), the
envs, the normalisers and the action generator; the learner the policy, the optimizer and the
minibatch RNG. Nothing is shared while both run, so a seed gives the same numbers whatever the
threads' timing. PPO needs nothing else: its ratio, value targets and bootstrap are computed from
the log-probs and values that the behaviour policy recorded in the rollout.
"""

from __future__ import annotations

import concurrent.futures
import sys
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import tensorflow as tf

from derl_rnn.data.batches import Rollout
from derl_rnn.policy import ActorCritic, build_policy
from derl_rnn.trainer import Parts, Trainer, timed


class Overlap:
    """The actor's copy of the learner's weights, the learner's thread, and the rollout collected
    during the last update (``pending``: the next update's data)."""

    def __init__(self, learner: ActorCritic, actor: ActorCritic):
        self.actor = actor
        pairs = list(zip(actor.variables, learner.variables, strict=True))
        for a, b in pairs:  # two policies built from one config create their variables in one order
            if a.shape != b.shape:
                raise ValueError(f"the actor's copy does not match the policy: {a.path} {a.shape}, {b.path} {b.shape}")
        self.sync = tf.function(lambda: [a.assign(b) for a, b in pairs], autograph=False)
        self.pool: concurrent.futures.ThreadPoolExecutor | None = None  # the learner's thread, while a run has it
        self.pending: Rollout | None = None

    def run(
        self, learn: Callable[[], dict[str, Any]], collect: Callable[[], Rollout | None]
    ) -> tuple[dict[str, Any], float, float]:
        """``learn()`` on the learner's thread while ``collect()`` runs on this one, the actor holding
        the weights from before ``learn`` -> (learn's metrics, collect's seconds, learn's seconds);
        what ``collect`` returned is ``pending``. An exception on either side is raised once both
        have stopped."""
        self.sync()
        if self.pool is None:
            self.pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="learner")
        learning = self.pool.submit(timed, learn)
        try:
            self.pending, rollout_s = timed(collect)
        except BaseException:
            concurrent.futures.wait([learning])
            raise
        metrics, update_s = learning.result()
        return metrics, rollout_s, update_s

    def close(self) -> None:
        """End the learner's thread (a later ``run`` starts another) and forget the pending rollout."""
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None
        self.pending = None


class OverlappedTrainer(Trainer):
    """The loop with each update beside the next rollout; a stop drops the rollout not yet trained on."""

    overlaps = True

    def build_parts(
        self, policy: ActorCritic, spaces: tuple[gym.Space, gym.Space], actor: ActorCritic | None = None
    ) -> Parts:
        self.overlap = Overlap(policy, build_policy(self.cfg, *spaces))  # the actor: a copy, one update behind
        return super().build_parts(policy, spaces, actor=self.overlap.actor)

    def iterate(self) -> tuple[dict, list]:
        """One update, on the rollout collected during the last one, while the next is collected."""
        start = time.perf_counter()
        first_s = 0.0
        rollout = self.overlap.pending
        if rollout is None:  # a start or a resume: nothing was collected during an update
            self.overlap.sync()
            rollout, first_s = timed(lambda: self._collect(self.env_steps))
        collected = self.env_steps + rollout.steps
        more = collected < self.cfg.total_steps
        metrics, rollout_s, update_s = self.overlap.run(
            lambda: self._learn(rollout), lambda: self._collect(collected) if more else None
        )
        metrics.update(rollout_s=first_s + rollout_s, update_s=update_s, iteration_s=time.perf_counter() - start)
        return self._advance(rollout, metrics)

    def _loop(self) -> None:
        try:
            super()._loop()
        except KeyboardInterrupt:
            if self.overlap.pending is not None:  # collected, not trained on, so not in the checkpoint
                print(
                    f"note: the {self.overlap.pending.steps:,} steps collected during the last update were not "
                    "trained on and are dropped (--overlap); a resume collects afresh from the checkpoint",
                    file=sys.stderr,
                )
            raise
        finally:
            self.overlap.close()
