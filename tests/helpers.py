"""Small configs and runners shared by the tests."""

from derl_rnn.cli import parse_config
from derl_rnn.config import TrainConfig
from derl_rnn.trainer import Trainer


def config(*flags: str) -> TrainConfig:
    return parse_config(list(flags))[0]


def trainer(*flags: str, run_dir: str = "/nonexistent") -> Trainer:
    return Trainer(config(*flags), run_dir)
