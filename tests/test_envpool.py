"""EnvPool as the runner's envs, under the pipeline: the same dynamics, rewards and episode ends as gymnasium's env
for the same actions, every stored step a real one, the truncation's final observation kept."""

import gymnasium as gym
import numpy as np
import pytest

from tests.helpers import requires_extra, trainer

requires_extra("envpool", "envpool")

from derl_rnn.envs.backends.envpool import EnvPoolEnvs  # noqa: E402
from derl_rnn.envs.pipeline import EnvPipeline  # noqa: E402
from derl_rnn.envs.spec import EnvSpec  # noqa: E402


def test_steps_are_gymnasiums_for_the_same_state_and_actions():
    """Each episode's start state is copied into gymnasium's env (the cart-pole's observation is its
    whole state), then both take the same random actions: every observation, reward and end agrees."""
    spec = EnvSpec("InvertedPendulum-v5")
    pool = EnvPipeline(EnvPoolEnvs(spec, 2), spec)
    obs = pool.reset(seed=0)
    env = gym.make("InvertedPendulum-v5")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    ends = 0
    while ends < 8:
        env.unwrapped.set_state(obs[0, :2].copy(), obs[0, 2:].copy())
        length = 0
        while True:
            action = rng.uniform(-3, 3, (2, 1))
            got = pool.step(action)
            want_obs, want_reward, want_term, _, _ = env.step(action[0])
            length += 1
            ended = got.terminated[0] or got.truncated[0]
            np.testing.assert_array_equal(got.final_obs[0] if ended else got.obs[0], want_obs)
            assert (got.reward[0], got.terminated[0]) == (want_reward, want_term)
            if ended:
                assert got.episode_length[0] == length and got.episode_return[0] == length - 1  # 1 a step, 0 at the end
                assert np.abs(got.obs[0]).max() <= 0.01  # a new episode's start (reset noise 0.01), not the end
                obs, ends = got.obs, ends + 1
                break
            assert got.episode_length[0] == 0
    pool.close()


def test_truncation_keeps_the_final_observation_and_starts_a_new_episode():
    spec = EnvSpec("InvertedPendulum-v5", mask_obs=(2,), reward="cartpole-report")
    pool = EnvPipeline(EnvPoolEnvs(spec, 3, max_episode_steps=4), spec)
    pool.reset(seed=1)
    for _ in range(4):
        got = pool.step(np.full((3, 1), 0.5))
    assert got.truncated.all() and not got.terminated.any()
    assert (got.episode_length == 4).all()
    np.testing.assert_allclose(got.reward, 1 - 0.2 * 0.25)  # the report's reward, 1 - q u^2
    assert (got.obs[:, 2] == 0).all() and (got.final_obs[:, 2] == 0).all()  # the masked entry
    assert np.abs(got.obs).max() <= 0.01 < np.abs(got.final_obs).max()
    pool.close()


@pytest.mark.slow
def test_the_runner_stores_only_real_steps_and_ppo_updates_on_them():
    t = trainer("--vec-env", "envpool", "--num-envs", "4", "--norm-obs", "false", "--total-steps", "512")
    t.runner.reset(seed=0)
    rollout = t.runner.collect(60)
    done = rollout.done[:-1]
    assert done.sum() >= 4 and len(rollout.episodes) == rollout.done.sum()
    assert (np.abs(rollout.obs[1:][done]).max(-1) <= 0.01).all()  # each step after an end starts afresh
    assert (np.abs(rollout.obs[1:][~done]).max(-1) > 0.01).any()
    assert sum(length for _, length in rollout.episodes) <= rollout.obs.shape[0] * 4
    metrics = t.alg.update(t.alg.prepare(rollout), 0.0, t.rng)
    assert all(np.isfinite(v) for v in metrics.values())
    t.envs.close()


def test_an_env_envpool_lacks_is_a_clear_error():
    with pytest.raises(ValueError, match="EnvPool has no env 'tests.toy_envs:Countdown-v0'"):
        EnvPoolEnvs(EnvSpec("tests.toy_envs:Countdown-v0"), 2)
