"""--overlap: the actor collects rollout k+1 with the weights from before update k (a lag of exactly
one update), each seed gives the same numbers every run, and REINFORCE refuses it."""

import numpy as np
import pytest

from tests.helpers import config, trainer
from tests.test_training import TINY, rows, train, without_wall_clock

FLAGS = [*TINY, "--policy", "gru", "--units", "8", "--overlap", "true"]


def weights(policy) -> list[np.ndarray]:
    return [v.numpy().copy() for v in policy.variables]


def same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.slow
def test_the_actor_collects_with_the_weights_from_before_the_update():
    t = trainer(*FLAGS, "--total-steps", "256")
    t.runner.reset(seed=0)
    before = weights(t.policy)
    t.iterate()  # rollout 0 with w0; update 0 (w0 -> w1) while rollout 1 is collected with w0
    pending = t.overlap.pending
    assert pending is not None and pending.steps == 64 and t.env_steps == 64
    assert same(weights(t.overlap.actor), before) and not same(weights(t.policy), before)
    # the pending rollout's recorded values are w0's, not w1's
    value = t.overlap.actor.make_value()
    np.testing.assert_allclose(value(pending.obs[0], pending.state[0]).numpy(), pending.value[0], rtol=1e-6)
    after_first = weights(t.policy)
    t.iterate()  # update 1 on rollout 1 (w1 -> w2) while rollout 2 is collected with w1
    assert same(weights(t.overlap.actor), after_first) and t.env_steps == 128


@pytest.mark.slow
def test_the_last_update_collects_nothing_more():
    t = trainer(*FLAGS, "--total-steps", "128")
    t.runner.reset(seed=0)
    t.iterate()
    t.iterate()
    assert t.env_steps == 128 and t.overlap.pending is None


@pytest.mark.slow
def test_overlap_gives_the_same_numbers_every_run_and_resumes_to_its_total(tmp_path):
    flags = " ".join(FLAGS) + " --total-steps 256 --seed 3"
    for name in ("a", "b"):
        assert train(tmp_path, name, flags) == 0
    a, b = rows(tmp_path / "a"), rows(tmp_path / "b")
    assert len(a) == 4 and without_wall_clock(a) == without_wall_clock(b)
    synchronous = " ".join(TINY) + " --policy gru --units 8 --total-steps 256 --seed 3"
    assert train(tmp_path, "sync", synchronous) == 0  # a lag of one update: other numbers after the first
    sync = without_wall_clock(rows(tmp_path / "sync"))
    assert without_wall_clock(a)[0] == sync[0] and without_wall_clock(a)[1:] != sync[1:]
    assert train(tmp_path, "a", f"--resume {tmp_path / 'a'} --total-steps 384") == 0
    assert [int(r["step"]) for r in rows(tmp_path / "a")] == [64, 128, 192, 256, 320, 384]


def test_reinforce_refuses_overlap(capsys):
    with pytest.raises(SystemExit) as stop:
        config("--alg", "reinforce", "--overlap", "true")
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and "--overlap true needs --alg ppo" in err
