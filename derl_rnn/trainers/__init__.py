"""The training loop's variants, each a ``Trainer`` subclass: ``overlapped`` (``--overlap``: each
update beside the next rollout) and ``warm`` (``derl_rnn.train``'s session, which reuses an earlier
run's compiled programs)."""

from __future__ import annotations

from derl_rnn.config import TrainConfig
from derl_rnn.trainer import Trainer


def trainer_class(cfg: TrainConfig, warm: bool = False) -> type[Trainer]:
    """The loop ``cfg`` asks for: overlapped with ``--overlap``, else warm (where asked) or plain.
    An overlapped run compiles afresh: its actor's copy of the weights is not kept."""
    if cfg.overlap:
        from derl_rnn.trainers.overlapped import OverlappedTrainer

        return OverlappedTrainer
    if warm:
        from derl_rnn.trainers.warm import WarmTrainer

        return WarmTrainer
    return Trainer
