"""The envs' own parts against gymnasium's, bit for bit: every backend under the pipeline against
gymnasium's SyncVectorEnv of the wrapped env, the MuJoCo batch against the serial backend and its
constants against gymnasium's env, RunningMoments against RunningMeanStd."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers.utils import RunningMeanStd

import tests.space_envs  # noqa: F401  (registers CueAndSign)
import tests.toy_envs  # noqa: F401  (registers the Countdown envs)
from derl_rnn.data.spaces import map_obs
from derl_rnn.envs.backends.base import VecStep
from derl_rnn.envs.make import sync_vec_env
from derl_rnn.envs.normalizers import RunningMoments
from derl_rnn.envs.pipeline import TrainingStep, make_training_envs
from derl_rnn.envs.spec import EnvSpec


def gymnasium_step(obs, reward, terminated, truncated, info) -> TrainingStep:
    """A SyncVectorEnv's step of ``make_env``'s envs as the pipeline gives it: the episode statistics
    from the ``RecordEpisodeStatistics`` inside them."""
    ret, length = np.zeros(len(reward)), np.zeros(len(reward), np.int64)
    if "final_info" in info:
        ended = info["final_info"]["_episode"]
        ret[ended], length[ended] = info["final_info"]["episode"]["r"][ended], info["final_info"]["episode"]["l"][ended]
    return TrainingStep(*VecStep.from_gymnasium(obs, reward, terminated, truncated, info), ret, length)


def assert_same(got, want, where: str) -> None:
    for field, a, b in zip(TrainingStep._fields, got, want):
        what = f"{field} {where}"
        map_obs(lambda x, y, what=what: assert_equal(x, y, what), a, b)


def assert_equal(a: np.ndarray, b: np.ndarray, what: str) -> None:
    assert a.dtype == b.dtype, what
    np.testing.assert_array_equal(a, b, err_msg=what)


@pytest.mark.parametrize("vec_env", ["serial", "async"])
@pytest.mark.parametrize(
    "spec",
    [
        EnvSpec("InvertedPendulum-v5"),
        EnvSpec("InvertedPendulum-v5", mask_obs=(1, 3), reward="cartpole-report", obs_extras=True),
        EnvSpec("CartPole-v1", obs_extras=True),
        EnvSpec("tests.toy_envs:CountdownTrunc-v0"),
        EnvSpec("tests.space_envs:CueAndSign-v0", drop_obs=("mission",), obs_extras=True),
    ],
)
def test_every_backend_steps_as_gymnasiums_sync_vector_env(spec, vec_env):
    n = 3
    ours, theirs = make_training_envs(EnvSpec(**{**vars(spec), "vec_env": vec_env}), n), sync_vec_env(spec, n)
    assert ours.single_observation_space == theirs.single_observation_space
    map_obs(lambda a, b: assert_equal(a, b, "reset"), ours.reset(seed=7), theirs.reset(seed=7)[0])
    space = theirs.action_space
    space.seed(1)
    ended = 0
    for t in range(300):
        actions = space.sample()
        if t == 150:  # a reset without a seed carries on each env's own generator
            map_obs(lambda a, b: assert_equal(a, b, "reset"), ours.reset(), theirs.reset()[0])
        got = ours.step(actions)
        assert_same(got, gymnasium_step(*theirs.step(actions)), f"at step {t}")
        ended += int((got.terminated | got.truncated).sum())
    assert ended >= 10  # episodes ended, and the envs reset, on the way
    ours.close()
    theirs.close()


@pytest.mark.parametrize(
    "spec, steps",
    [
        pytest.param(EnvSpec("InvertedPendulum-v5"), 3000, marks=pytest.mark.slow),  # random actions: short episodes
        (EnvSpec("InvertedPendulum-v5", {"max_episode_steps": 7}, mask_obs=(2,), reward="cartpole-report"), 600),
        (EnvSpec("InvertedPendulum-v5", {"reset_noise_scale": 0.1}, obs_extras=True), 600),
        pytest.param(EnvSpec("InvertedDoublePendulum-v5"), 3000, marks=pytest.mark.slow),
        (EnvSpec("InvertedDoublePendulum-v5", {"max_episode_steps": 9, "healthy_reward": 3.0}), 600),
    ],
)
def test_the_mujoco_batch_steps_as_gymnasiums_envs(spec, steps):
    """The same seeds and actions: the same observations, rewards, ends and episode statistics."""
    n = 4
    ours = make_training_envs(EnvSpec(**{**vars(spec), "vec_env": "mujoco"}), n)
    theirs = make_training_envs(spec, n)
    assert type(ours.backend).__name__ == "MujocoBatchEnvs"
    map_obs(lambda a, b: assert_equal(a, b, "reset"), ours.reset(seed=3), theirs.reset(seed=3))
    rng = np.random.default_rng(0)
    ended = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32) * (t % 3 != 0)  # some steps: no push
        if t == steps // 2:
            map_obs(lambda a, b: assert_equal(a, b, "reset"), ours.reset(), theirs.reset())
        got = ours.step(actions)
        assert_same(got, theirs.step(actions), f"at step {t}")
        for kind in ended:
            ended[kind] += int(getattr(got, kind).sum())
    assert ended["terminated"] >= 50 and (ended["truncated"] >= 50 or "max_episode_steps" not in spec.kwargs)


@pytest.mark.parametrize(
    "env_id, kwargs",
    [
        ("InvertedPendulum-v5", {}),
        ("InvertedPendulum-v5", {"reset_noise_scale": 0.05}),
        ("InvertedDoublePendulum-v5", {}),
        ("InvertedDoublePendulum-v5", {"healthy_reward": 2.5, "reset_noise_scale": 0.2}),
    ],
)
def test_the_mujoco_batchs_constants_are_those_of_gymnasiums_env(env_id, kwargs):
    """The batch reads them from public API (the constructor's arguments); this reads the numbers the
    env itself uses, so that a gymnasium release that moves one fails here, not silently in training."""
    from derl_rnn.envs.backends.mujoco_batch import MujocoBatchEnvs

    env = gym.make(env_id, **kwargs).unwrapped
    batch = MujocoBatchEnvs(EnvSpec(env_id, kwargs), 1)
    assert batch.noise == env._reset_noise_scale
    assert batch.frame_skip == env.frame_skip
    if env_id == "InvertedDoublePendulum-v5":
        assert batch.constants["healthy_reward"] == env._healthy_reward
    env.close()


def test_the_mujoco_batch_refuses_what_it_does_not_know():
    from derl_rnn.envs.backends.mujoco_batch import MujocoBatchEnvs

    with pytest.raises(ValueError, match="--vec-env mujoco steps InvertedPendulum-v5, .*; not 'CartPole-v1'"):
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
