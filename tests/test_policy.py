"""The actor-critic's critics: one of its own (``same``, another kind), or a value head on the
actor's core (``shared``), whose memory the value loss then trains too; and the layers between a
core and each head (``--head-units``)."""

import numpy as np
import pytest
import tensorflow as tf

from tests.helpers import trainer

FLAGS = ["--env", "CartPole-v1", "--policy", "gru", "--units", "8"]


def from_first_state(state0):
    """The stored state and the restarts of sequences that start from ``state0`` (B, S) and carry their own after."""
    length = 5
    state = tf.repeat(state0[:, None], length, axis=1)
    return state, tf.constant(np.eye(1, length, dtype=np.float32).repeat(state0.shape[0], 0))


def gradient(policy, obs, state0, of="value"):
    """d(sum over a sequence of its values, or of its action parameters) / d(each trainable
    variable), None where it does not reach."""
    with tf.GradientTape() as tape:
        params, values = policy.forward_sequences(obs, *from_first_state(state0))
        total = tf.reduce_sum(values if of == "value" else params)
    return dict(zip([v.path for v in policy.trainable_variables], tape.gradient(total, policy.trainable_variables)))


def sequence(policy, seed=0):
    rng = np.random.default_rng(seed)
    obs = tf.constant(rng.normal(size=(3, 5, 4)), tf.float32)
    return obs, tf.constant(rng.normal(size=(3, policy.state_size)), tf.float32)


def assert_sequence_is_its_steps(policy, obs, state0):
    """A sequence's action parameters and values are those of its steps, one at a time."""
    params, values = policy.forward_sequences(obs, *from_first_state(state0))
    state = state0
    for t in range(obs.shape[1]):
        step_params, value, state = policy.step(obs[:, t], state)
        np.testing.assert_allclose(step_params.numpy(), params[:, t].numpy(), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(value.numpy(), values[:, t].numpy(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("critic, reaches_actor", [("same", False), ("shared", True)])
def test_a_shared_critic_is_a_head_on_the_actors_core(critic, reaches_actor):
    policy = trainer(*FLAGS, "--critic", critic).policy
    assert (policy.critic is None) == (critic == "shared")
    assert policy.state_size == (8 if critic == "shared" else 16)
    obs, state0 = sequence(policy)
    grads = gradient(policy, obs, state0)
    assert (grads["actor_cell/kernel"] is not None) == reaches_actor
    assert_sequence_is_its_steps(policy, obs, state0)


@pytest.mark.parametrize("critic", ["same", "shared"])
def test_head_units_put_relu_layers_of_their_own_before_each_head(critic):
    policy = trainer(*FLAGS, "--critic", critic, "--head-units", "[6, 5]").policy
    assert [(layer.name, layer.units) for layer in policy.pi_body] == [("pi_body0", 6), ("pi_body1", 5)]
    assert [(layer.name, layer.units) for layer in policy.v_body] == [("v_body0", 6), ("v_body1", 5)]
    assert policy.pi_head.kernel.shape[0] == 5 and policy.v_head.kernel.shape[0] == 5
    obs, state0 = sequence(policy)
    value, action = gradient(policy, obs, state0), gradient(policy, obs, state0, of="action")
    # each head's layers are its own: the value's loss trains the value's, the policy's the policy's
    assert value["v_body0/kernel"] is not None and value["pi_body0/kernel"] is None
    assert action["pi_body0/kernel"] is not None and action["v_body0/kernel"] is None
    assert action["actor_cell/kernel"] is not None
    assert_sequence_is_its_steps(policy, obs, state0)


def test_bad_head_units_are_refused_in_one_line():
    from derl_rnn.config import PPOConfig

    for bad in ([0], [8, -1], [2.5], [True], "8"):
        with pytest.raises(ValueError) as refused:
            PPOConfig(head_units=bad)
        assert str(refused.value).startswith("--head-units must be a JSON list"), bad


@pytest.mark.parametrize("flags", [["--policy", "lstm"], ["--policy", "mlp", "--critic", "gru"], ["--policy", "ltc"]])
def test_a_restart_inside_a_sequence_takes_the_stored_state_there(flags):
    """One loop over both cores, restarting from the stored state at an episode's first step,
    gives what stepping the policy gives when its state is replaced there."""
    policy = trainer("--env", "CartPole-v1", "--units", "8", *flags).policy
    rng = np.random.default_rng(1)
    obs = tf.constant(rng.normal(size=(3, 8, 4)), tf.float32)
    stored = tf.constant(rng.normal(size=(3, 8, policy.state_size)), tf.float32)
    restart = np.zeros((3, 8), np.float32)
    restart[:, 0] = restart[0, 3] = restart[1, 5] = restart[2, 1] = 1
    params, values = policy.forward_sequences(obs, stored, tf.constant(restart))
    state = stored[:, 0]
    for t in range(obs.shape[1]):
        state = tf.where(restart[:, t, None] > 0, stored[:, t], state)
        step_params, value, state = policy.step(obs[:, t], state)
        np.testing.assert_allclose(step_params.numpy(), params[:, t].numpy(), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(value.numpy(), values[:, t].numpy(), rtol=1e-5, atol=1e-6)
