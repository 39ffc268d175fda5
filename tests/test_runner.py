"""The runner: inner states reset at episode starts, truncation bootstrap values, episode stats."""

import copy
import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_equal

import tests.toy_envs  # noqa: F401  (registers the toy envs)
from tests.helpers import assert_sequences_replay_the_rollout, trainer

COUNTDOWN = ["--env", "tests.toy_envs:Countdown-v0", "--policy", "gru", "--units", "8", "--num-envs", "2"]


def test_state_is_zero_exactly_at_episode_starts():
    t = trainer(*COUNTDOWN, "--norm-obs", "false")
    t.runner.reset(seed=0)
    ro = t.runner.collect(9)
    norms = np.abs(ro.state).sum(-1)  # (T, N)
    starts = (np.arange(9) % 3 == 0)[:, None].repeat(2, 1)  # episodes of length 3
    assert (norms[starts] == 0).all()
    assert (norms[~starts] > 0).all()
    np.testing.assert_array_equal(ro.terminated[:, 0], np.arange(9) % 3 == 2)
    assert ro.episodes == [(3.0, 3)] * 6


def test_without_reset_an_episode_starts_from_the_state_the_last_one_ended_with():
    t = trainer(*COUNTDOWN, "--norm-obs", "false", "--reset-state", "false", "--seq-len", "4")
    t.runner.reset(seed=0)
    ro = t.runner.collect(9)
    _, _, _, after = t.runner.act(ro.obs[2], ro.state[2])  # the state the first episodes ended with
    np.testing.assert_allclose(ro.state[3], after.numpy(), rtol=1e-6)
    assert (np.abs(ro.state[1:]).sum(-1) > 0).all() and not ro.state[0].any()  # zeros at the run's start only
    assert_sequences_replay_the_rollout(t)  # training starts each sequence from the state acting had


def test_a_rollout_is_its_own_record_the_next_collection_leaves_it_as_it_was():
    t = trainer("--env", "tests.toy_envs:CountdownTrunc-v0", "--policy", "mlp", "--num-envs", "2")
    t.runner.reset(seed=0)
    first = t.runner.collect(6)
    kept = copy.deepcopy(first)
    second = t.runner.collect(6)
    for field in dataclasses.fields(first):
        assert_equal(getattr(first, field.name), getattr(kept, field.name))
    assert second.episodes and second.episodes is not first.episodes


def test_truncated_steps_carry_the_value_of_the_final_observation():
    t = trainer(
        "--env", "tests.toy_envs:CountdownTrunc-v0", "--policy", "mlp", "--num-envs", "2", "--norm-obs", "false"
    )
    t.runner.reset(seed=0)
    ro = t.runner.collect(6)
    trunc = ro.truncated[:, 0]
    np.testing.assert_array_equal(trunc, [0, 0, 0, 1, 0, 0])
    expected = t.runner.value(np.array([[96.0, 1.0]] * 2, np.float32), np.zeros((2, 0), np.float32))
    np.testing.assert_allclose(ro.final_value[3], expected.numpy(), rtol=1e-6)
    assert (ro.final_value[~ro.truncated] == 0).all()
    # the step after the cut is a fresh episode's first observation, not the final one
    np.testing.assert_array_equal(ro.obs[4, 0], [100.0, 1.0])


def test_one_episode_each_marks_later_steps_invalid():
    t = trainer("--alg", "reinforce", "--env", "tests.toy_envs:Countdown-v0", "--num-envs", "2")
    t.runner.reset(seed=0)
    ro = t.runner.collect(10, one_episode_each=True)
    assert ro.valid.shape[0] == 3 and ro.valid.all()  # both episodes end at step 3: loop stops


def test_box_actions_are_clipped_for_the_env_but_stored_raw():
    t = trainer("--env", "tests.toy_envs:CountdownBox-v0", "--num-envs", "4", "--norm-obs", "false")
    t.policy.log_std.assign([2.0])  # std e^2: samples far outside [-1, 1]
    t.runner.reset(seed=0)
    ro = t.runner.collect(5)
    assert np.abs(ro.action).max() > 1.0


def test_masked_observation_entries_are_zero_and_async_envs_agree():
    flags = ("--env", "tests.toy_envs:Countdown-v0", "--num-envs", "2", "--norm-obs", "false", "--mask-obs", "0")
    rollouts = []
    for vec_env in ("serial", "async"):
        t = trainer(*flags, "--vec-env", vec_env)
        t.runner.reset(seed=0)
        rollouts.append(t.runner.collect(4))
        t.envs.close()
    assert (rollouts[0].obs[..., 0] == 0).all() and (rollouts[0].obs[..., 1] == 1).all()
    for k in ("obs", "reward", "terminated"):
        np.testing.assert_array_equal(getattr(rollouts[0], k), getattr(rollouts[1], k))


@pytest.mark.parametrize(
    "env, where",
    [
        pytest.param("InvertedPendulum-v5", ["--vec-env", "async"], marks=pytest.mark.slow),  # subprocesses
        ("tests.toy_envs:CountdownTrunc-v0", ["--vec-env", "async"]),
        ("InvertedPendulum-v5", ["--vec-env", "mujoco"]),
    ],
)
def test_every_backend_collects_the_same_rollout_bit_for_bit(env, where):
    """The envs in subprocesses, or the MuJoCo batch: the same observations, actions, episode ends,
    truncation values and episode statistics as the envs stepped in this process."""
    rollouts = []
    for flags in (["--vec-env", "serial"], where):
        t = trainer("--env", env, "--policy", "gru", "--units", "8", "--num-envs", "3", *flags)
        t.runner.reset(seed=0)
        rollouts.append([t.runner.collect(25), t.runner.collect(25)])
        t.envs.close()
    assert sum(ro.done.sum() for ro in rollouts[0]) >= 3  # episodes end, and the envs reset, on the way
    for here, there in zip(*rollouts):
        for field in dataclasses.fields(here):
            assert_equal(getattr(here, field.name), getattr(there, field.name))


def test_report_reward_trains_on_1_minus_q_u2_but_logs_the_envs_own_return():
    t = trainer(
        "--env",
        "InvertedPendulum-v5",
        "--num-envs",
        "1",
        "--reward",
        "cartpole-report",
        "--control-penalty",
        "0.5",
        "--norm-obs",
        "false",
        "--norm-reward",
        "false",
    )
    t.runner.reset(seed=0)
    ro = t.runner.collect(200)
    u = np.clip(ro.action[..., 0], -3, 3)
    term = ro.terminated
    np.testing.assert_allclose(ro.reward[~term], 1 - 0.5 * u[~term] ** 2, rtol=1e-5)
    assert (ro.reward[term] == -2).all() and term.sum() >= 1
    first_len = int(np.argmax(term[:, 0])) + 1
    # the env's own return: InvertedPendulum-v5 pays 1 per step that does not terminate
    assert ro.episodes[0] == (float(first_len - 1), first_len)


@pytest.mark.parametrize("policy, seq_len", [("gru", 1), ("gru", 5), ("lstm", 3), ("mlp", 4)])
def test_training_pass_over_sequences_reproduces_the_rollouts_log_probs_and_values(policy, seq_len):
    """Stored states, resets at episode starts, cutting and padding all agree with what was acted."""
    t = trainer(
        "--env", "CartPole-v1", "--policy", policy, "--units", "8", "--num-envs", "3", "--seq-len", str(seq_len)
    )
    assert_sequences_replay_the_rollout(t)  # several CartPole episodes end inside, one runs past the end


@pytest.mark.slow
def test_dopri_bptt_trains_without_xla_and_everything_else_with_it():
    t = trainer(
        "--env",
        "CartPole-v1",
        "--policy",
        "ltc",
        "--units",
        "3",
        "--num-envs",
        "2",
        "--solver",
        "dopri",
        "--critic",
        "mlp",
        "--epochs",
        "1",
        "--minibatches",
        "2",
    )
    assert not t.policy.xla_differentiable
    t.runner.reset(seed=0)
    metrics = t.alg.update(t.alg.prepare(t.runner.collect(4)), 0.0, t.rng)
    assert np.isfinite(metrics["policy_loss"])
    assert trainer("--policy", "ltc", "--grad", "adjoint", "--solver", "dopri").policy.xla_differentiable


@pytest.mark.parametrize("flags", [["--policy", "ltc"], ["--policy", "gru", "--env", "CartPole-v1"]])
def test_the_act_steps_two_xla_programs_give_the_bits_of_one(flags):
    """make_act compiles the network and the action's choice as two XLA programs, for speed; the
    actions, log-probs, values and states must be those of the whole step as one program."""
    import tensorflow as tf

    policy = trainer(*flags, "--num-envs", "4").policy

    def one_program(generator):
        @tf.function(jit_compile=True, autograph=False)
        def act(obs, state):
            params, value, next_state = policy.step(obs, state)
            d = policy.dist(params)
            action = d.sample(seed=tf.cast(generator.make_seeds(1)[:, 0], tf.int32))
            return action, d.log_prob(action), value, next_state

        return act

    generators = [tf.random.Generator.from_seed(7) for _ in range(2)]
    ours, whole = policy.make_act(generators[0]), one_program(generators[1])
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs = tf.constant(rng.normal(size=(4, policy.obs_dim)), tf.float32)
        state = tf.constant(rng.normal(0, 0.5, (4, policy.state_size)), tf.float32)
        for a, b in zip(ours(obs, state), whole(obs, state)):
            assert_equal(a.numpy(), b.numpy())
