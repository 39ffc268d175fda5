"""derl_rnn: a minimal DERL-style RL framework for recurrent and continuous-time policies.

import derl_rnn
from derl_rnn.config import PPOConfig
run_dir = derl_rnn.train(PPOConfig(policy="ltc", total_steps=50_000))
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from derl_rnn.config import TrainConfig


def train(cfg: TrainConfig, resume: str = "") -> str:
    """Train the run ``cfg`` describes (or continue the run folder ``resume`` to ``cfg.total_steps``)
    -> its run folder. The Python twin of ``python -m derl_rnn.run``; raises ValueError on bad input.

    TensorFlow loads on the first call, not on ``import derl_rnn``, and as quietly as on the command
    line (``TF_CPP_MIN_LOG_LEVEL=0`` shows its start-up lines). A later call whose settings differ at
    most in the seed, the budget and the folder reuses what an earlier one compiled, and computes
    the same numbers (``derl_rnn.trainers.warm``; an ``overlap`` run compiles afresh)."""
    from derl_rnn.system.quiet import import_tensorflow

    import_tensorflow()
    from derl_rnn.run_files import run_folder
    from derl_rnn.trainers import trainer_class

    if resume:
        cfg = dataclasses.replace(run_folder.read_config(resume), total_steps=cfg.total_steps)
    run_dir = resume or run_folder.new_run_dir(cfg)
    trainer_class(cfg, warm=True)(cfg, run_dir, resume=bool(resume)).train()
    return run_dir
