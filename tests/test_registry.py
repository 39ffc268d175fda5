"""A cell kind is declared once, in ``cells.registry``: registering a new one makes it a policy
and a critic on the command line, in the config's rules and in training, with nothing else edited."""

import numpy as np
import pytest

from derl_rnn.cells import registry
from derl_rnn.config import PPOConfig
from derl_rnn.trainer import Trainer
from tests.helpers import config
from tests.test_training import TINY, rows


@pytest.fixture
def toy():
    registry.register("leaky", registry.CellKind("tests.toy_cell:LeakyCell"))
    yield "leaky"
    del registry.KINDS["leaky"]


def test_an_unregistered_kind_is_refused_with_the_kinds_there_are():
    with pytest.raises(ValueError, match="'leaky' is unknown; choose from mlp, gru, lstm"):
        PPOConfig(policy="leaky")


@pytest.mark.slow
def test_a_registered_cell_is_a_policy_and_a_critic_and_trains(toy, tmp_path):
    cfg = config(*TINY, "--policy", toy, "--critic", toy, "--units", "8", "--seq-len", "4", "--total-steps", "128")
    assert cfg.actor_critic == (toy, toy)
    assert "solver" in cfg.unused_settings() and "wiring" in cfg.unused_settings()  # not an ODE cell, not wired
    t = Trainer(cfg, str(tmp_path / "r"))
    assert t.policy.initial_state(2).shape == (2, 16)  # the actor's 8 and the critic's 8
    before = [w.copy() for w in t.policy.get_weights()]
    t.train()
    after = t.policy.get_weights()
    assert len(rows(t.run_dir)) == 2 and all(np.isfinite(float(r["value_loss"])) for r in rows(t.run_dir))
    assert not any(np.array_equal(a, b) for a, b in zip(before, after, strict=True) if a.size > 1)


def test_a_taken_name_is_refused(toy):
    for name in ("gru", "mlp", toy):
        with pytest.raises(ValueError, match="is taken"):
            registry.register(name, registry.CellKind("tests.toy_cell:LeakyCell"))
