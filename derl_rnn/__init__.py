"""derl_rnn: a minimal DERL-style RL framework for recurrent and continuous-time policies.

import derl_rnn
from derl_rnn.config import PPOConfig
run_dir = derl_rnn.train(PPOConfig(policy="ltc", total_steps=50_000))
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from derl_rnn.config import TrainConfig


def train(cfg: TrainConfig, resume: str = "") -> str:
    """Train the run ``cfg`` describes -> its run folder (see ``derl_rnn.trainer.train``).

    TensorFlow loads on the first call, not on ``import derl_rnn``."""
    from derl_rnn.trainer import train as _train

    return _train(cfg, resume)
