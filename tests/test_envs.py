"""The envs' own parts against gymnasium's, bit for bit: SerialEnvs against SyncVectorEnv,
MujocoBatchEnvs against SerialEnvs, RunningMoments against RunningMeanStd."""

import numpy as np
import pytest
from gymnasium.wrappers.utils import RunningMeanStd

import tests.toy_envs  # noqa: F401  (registers the Countdown envs)
from derl_rnn.envs.make import make_vec_env
from derl_rnn.envs.normalizers import RunningMoments
from derl_rnn.envs.serial import SerialEnvs, VecStep
from derl_rnn.envs.spec import EnvSpec


@pytest.mark.parametrize(
    "spec",
    [
        EnvSpec("InvertedPendulum-v5"),
        EnvSpec("InvertedPendulum-v5", mask_obs=(1, 3), reward="cartpole-report"),
        EnvSpec("CartPole-v1"),
        EnvSpec("tests.toy_envs:CountdownTrunc-v0"),
    ],
)
def test_serial_envs_step_as_gymnasiums_sync_vector_env(spec):
    n = 3
    ours, theirs = SerialEnvs(n, spec), make_vec_env(spec, n)
    np.testing.assert_array_equal(ours.reset(seed=7), theirs.reset(seed=7)[0])
    space = theirs.action_space
    space.seed(1)
    ended = 0
    for t in range(300):
        actions = space.sample()
        if t == 150:  # a reset without a seed carries on each env's own generator
            np.testing.assert_array_equal(ours.reset(), theirs.reset()[0])
        ours.send(0, actions)
        got, want = ours.receive(0), VecStep.from_gymnasium(*theirs.step(actions))
        for field, a, b in zip(VecStep._fields, got, want):
            assert a.dtype == b.dtype, field
            np.testing.assert_array_equal(a, b, err_msg=field)
        ended += int((got.terminated | got.truncated).sum())
    assert ended >= 10  # episodes ended, and the envs reset, on the way
    ours.close()
    theirs.close()


@pytest.mark.parametrize(
    "spec, steps",
    [
        (EnvSpec("InvertedPendulum-v5"), 3000),  # random actions: episodes of a few steps, terminated
        (EnvSpec("InvertedPendulum-v5", {"max_episode_steps": 7}, mask_obs=(2,), reward="cartpole-report"), 600),
        (EnvSpec("InvertedDoublePendulum-v5"), 3000),
        (EnvSpec("InvertedDoublePendulum-v5", {"max_episode_steps": 9}), 600),
    ],
)
def test_the_mujoco_batch_steps_as_gymnasiums_envs(spec, steps):
    """The same seeds and actions: the same observations, rewards, ends and episode statistics."""
    from derl_rnn.envs.mujoco_batch import MujocoBatchEnvs

    n = 4
    ours, theirs = MujocoBatchEnvs(spec, n), SerialEnvs(n, spec)
    np.testing.assert_array_equal(ours.reset(seed=3), theirs.reset(seed=3))
    rng = np.random.default_rng(0)
    ended = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32) * (t % 3 != 0)  # some steps: no push
        if t == steps // 2:
            np.testing.assert_array_equal(ours.reset(), theirs.reset())
        ours.send(0, actions)
        theirs.send(0, actions)
        got, want = ours.receive(0), theirs.receive(0)
        for field, a, b in zip(VecStep._fields, got, want):
            assert a.dtype == b.dtype, field
            np.testing.assert_array_equal(a, b, err_msg=f"{field} at step {t}")
        for kind in ended:
            ended[kind] += int(getattr(got, kind).sum())
    assert ended["terminated"] >= 50 and (ended["truncated"] >= 50 or "max_episode_steps" not in spec.kwargs)


def test_the_mujoco_batch_refuses_what_it_does_not_know():
    from derl_rnn.envs.mujoco_batch import MujocoBatchEnvs

    with pytest.raises(ValueError, match="--mujoco-batch true steps InvertedPendulum-v5, .*; not 'CartPole-v1'"):
        MujocoBatchEnvs(EnvSpec("CartPole-v1"), 2)


@pytest.mark.parametrize("shape, dtype", [((4,), np.float64), ((), np.float64), ((3,), np.float32)])
def test_running_moments_are_gymnasiums_running_mean_std(shape, dtype):
    rng = np.random.default_rng(0)
    ours, theirs = RunningMoments(shape), RunningMeanStd(shape=shape)
    for _ in range(2000):
        x = (rng.normal(size=(8, *shape)) * rng.uniform(0, 100) + rng.uniform(-50, 50)).astype(dtype)
        ours.update(x)
        theirs.update(x)
        np.testing.assert_array_equal(ours.mean, theirs.mean)
        np.testing.assert_array_equal(ours.var, theirs.var)
        assert ours.count == theirs.count
    assert ours.mean.dtype == theirs.mean.dtype == np.float64
