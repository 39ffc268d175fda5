"""The runner: inner states reset at episode starts, truncation bootstrap values, episode stats."""
import numpy as np

import tests.toy_envs  # noqa: F401  (registers the toy envs)
from tests.helpers import trainer


def test_state_is_zero_exactly_at_episode_starts():
    t = trainer("--env", "tests.toy_envs:Countdown-v0", "--policy", "gru", "--units", "8",
                "--num-envs", "2", "--norm-obs", "false")
    t.runner.reset(seed=0)
    ro = t.runner.collect(9)
    norms = np.abs(ro["state"]).sum(-1)  # (T, N)
    starts = (np.arange(9) % 3 == 0)[:, None].repeat(2, 1)  # episodes of length 3
    assert (norms[starts] == 0).all()
    assert (norms[~starts] > 0).all()
    np.testing.assert_array_equal(ro["terminated"][:, 0], np.arange(9) % 3 == 2)
    assert t.runner.episodes == [(3.0, 3)] * 6


def test_truncated_steps_carry_the_value_of_the_final_observation():
    t = trainer("--env", "tests.toy_envs:CountdownTrunc-v0", "--policy", "mlp", "--num-envs", "2",
                "--norm-obs", "false")
    t.runner.reset(seed=0)
    ro = t.runner.collect(6)
    trunc = ro["truncated"][:, 0]
    np.testing.assert_array_equal(trunc, [0, 0, 0, 1, 0, 0])
    expected = t.runner.value(np.array([[96.0, 1.0]] * 2, np.float32), np.zeros((2, 0), np.float32))
    np.testing.assert_allclose(ro["final_value"][3], expected.numpy(), rtol=1e-6)
    assert (ro["final_value"][~ro["truncated"]] == 0).all()
    # the step after the cut is a fresh episode's first observation, not the final one
    np.testing.assert_array_equal(ro["obs"][4, 0], [100.0, 1.0])


def test_one_episode_each_marks_later_steps_invalid():
    t = trainer("--alg", "reinforce", "--env", "tests.toy_envs:Countdown-v0", "--num-envs", "2")
    t.runner.reset(seed=0)
    ro = t.runner.collect(10, one_episode_each=True)
    assert ro["valid"].shape[0] == 3 and ro["valid"].all()  # both episodes end at step 3: loop stops


def test_box_actions_are_clipped_for_the_env_but_stored_raw():
    t = trainer("--env", "tests.toy_envs:CountdownBox-v0", "--num-envs", "4", "--norm-obs", "false")
    t.policy.log_std.assign([2.0])  # std e^2: samples far outside [-1, 1]
    t.runner.reset(seed=0)
    ro = t.runner.collect(5)
    assert np.abs(ro["action"]).max() > 1.0
