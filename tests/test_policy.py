"""The actor-critic's critics: one of its own (``same``, another kind), or a value head on the
actor's core (``shared``), whose memory the value loss then trains too."""

import numpy as np
import pytest
import tensorflow as tf

from tests.helpers import trainer

FLAGS = ["--env", "CartPole-v1", "--policy", "gru", "--units", "8"]


def value_gradient(policy, obs, state0):
    """d(sum of the values over a sequence) / d(each trainable variable), None where it does not reach."""
    with tf.GradientTape() as tape:
        _, values = policy.forward_sequences(obs, state0)
        total = tf.reduce_sum(values)
    return dict(zip([v.path for v in policy.trainable_variables], tape.gradient(total, policy.trainable_variables)))


@pytest.mark.parametrize("critic, reaches_actor", [("same", False), ("shared", True)])
def test_a_shared_critic_is_a_head_on_the_actors_core(critic, reaches_actor):
    policy = trainer(*FLAGS, "--critic", critic).policy
    assert (policy.critic is None) == (critic == "shared")
    assert policy.state_size == (8 if critic == "shared" else 16)
    rng = np.random.default_rng(0)
    obs = tf.constant(rng.normal(size=(3, 5, 4)), tf.float32)
    state0 = tf.constant(rng.normal(size=(3, policy.state_size)), tf.float32)
    grads = value_gradient(policy, obs, state0)
    assert (grads["actor_cell/kernel"] is not None) == reaches_actor
    # a sequence's values are those of its steps, one at a time
    _, values = policy.forward_sequences(obs, state0)
    state = state0
    for t in range(5):
        _, value, state = policy.act(obs[:, t], state)
        np.testing.assert_allclose(value.numpy(), values[:, t].numpy(), rtol=1e-5, atol=1e-6)
