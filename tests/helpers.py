"""Small configs and runners shared by the tests."""
from derl_rnn.run import parse, validate
from derl_rnn.trainer import Trainer


def config(*flags: str):
    cfg, _ = parse(list(flags))
    validate(cfg)
    return cfg


def trainer(*flags: str, run_dir: str = "/nonexistent") -> Trainer:
    return Trainer(config(*flags), run_dir)
