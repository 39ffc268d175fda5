"""A warm session: ``derl_rnn.train`` reuses the programs an earlier call of the same settings
compiled, and a run computes the same numbers warm as cold."""

import dataclasses

import pytest

import derl_rnn
from derl_rnn.trainers import warm
from tests.helpers import config
from tests.test_training import TINY, rows, without_wall_clock

GRU = ["--policy", "gru", "--units", "8", "--total-steps", "128"]


def settings(*flags: str, seed: int = 0):
    return config(*TINY, *GRU, *flags, "--seed", str(seed))


def kept(cfg):
    """The compiled parts kept for ``cfg``'s settings (left kept)."""
    compiled = warm.take(cfg)
    if compiled is not None:
        warm.keep(cfg, compiled)
    return compiled


def train(tmp_path, name: str, cfg) -> list[dict]:
    return without_wall_clock(rows(derl_rnn.train(dataclasses.replace(cfg, logdir=str(tmp_path), run_name=name))))


@pytest.mark.slow
def test_a_warm_run_computes_what_a_cold_one_does(tmp_path):
    warm.clear()
    cold = train(tmp_path, "cold", settings(seed=1))
    compiled = kept(settings())
    assert compiled is not None
    other = train(tmp_path, "other", settings(seed=2))  # warm, another seed
    again = train(tmp_path, "again", settings(seed=1))  # warm, the first seed again
    assert kept(settings()) is compiled  # one set of programs served all three
    assert again == cold and other != cold


def test_only_runs_that_differ_in_what_no_program_reads_share_programs():
    base = settings()
    assert warm.key(dataclasses.replace(base, seed=7, total_steps=256, run_name="x")) == warm.key(base)
    for changed in ({"units": 16}, {"lr": 1e-3}, {"num_envs": 4}, {"ent_coef": 0.1}):
        assert warm.key(dataclasses.replace(base, **changed)) != warm.key(base), changed


def test_a_session_keeps_the_programs_of_its_last_few_settings():
    warm.clear()
    cfgs = [settings("--lr", str(lr)) for lr in (1e-3, 2e-3, 3e-3)]
    for cfg in cfgs:
        warm.keep(cfg, object())
    assert [kept(c) is not None for c in cfgs] == [False, True, True]
    warm.clear()


def test_the_loop_is_chosen_by_the_config_and_an_overlapped_run_is_never_warm():
    from derl_rnn.trainer import Trainer
    from derl_rnn.trainers import trainer_class
    from derl_rnn.trainers.overlapped import OverlappedTrainer

    assert trainer_class(settings()) is Trainer and trainer_class(settings(), warm=True) is warm.WarmTrainer
    assert trainer_class(settings("--overlap", "true"), warm=True) is OverlappedTrainer


def test_a_loop_refuses_a_config_whose_overlap_it_would_ignore():
    from derl_rnn.trainer import Trainer

    with pytest.raises(ValueError, match="--overlap true is not what Trainer runs"):
        Trainer(settings("--overlap", "true"), "/nonexistent")
