"""PPO and REINFORCE losses on a tiny padded batch, against numpy by hand."""

import numpy as np
import tensorflow as tf

from derl_rnn.algs.ppo import ppo_loss
from derl_rnn.algs.reinforce import reinforce_loss
from derl_rnn.data import SequenceBatch

MASK = np.array([[1, 1, 0], [1, 0, 0]], np.float32)
REAL = MASK > 0


def batch(**extra):
    zeros = tf.zeros(MASK.shape)
    return SequenceBatch(
        obs=zeros[..., None],
        action=zeros,
        state0=zeros[:, :0],
        mask=tf.constant(MASK),
        **{k: tf.constant(v, tf.float32) for k, v in extra.items()},
    )


def test_ppo_loss_matches_hand_computation_and_ignores_padding():
    old_logp = np.array([[-1.0, -0.5, 9.0], [-2.0, 9.0, 9.0]])
    logp = np.array([[-0.7, -0.6, -50.0], [-2.5, 50.0, 3.0]])  # padding holds garbage on purpose
    adv = np.array([[1.0, -2.0, 100.0], [0.5, 100.0, 100.0]])
    value = np.array([[0.0, 1.0, 5.0], [2.0, 5.0, 5.0]])
    ret = np.array([[1.0, 0.5, -9.0], [1.0, -9.0, -9.0]])
    new_v = np.array([[0.5, 2.0, 7.0], [1.0, 7.0, 7.0]])
    ent = np.array([[0.3, 0.1, 99.0], [0.2, 99.0, 99.0]])
    clip, vf, ec = 0.2, 0.5, 0.01
    loss, stats = ppo_loss(
        tf.constant(logp, tf.float32),
        tf.constant(ent, tf.float32),
        tf.constant(new_v, tf.float32),
        batch(logp=old_logp, adv=adv, value=value, ret=ret),
        clip,
        vf,
        ec,
    )
    a = adv[REAL]
    a = (a - a.mean()) / (a.std() + 1e-8)
    ratio = np.exp(logp[REAL] - old_logp[REAL])
    pg = -np.minimum(ratio * a, np.clip(ratio, 1 - clip, 1 + clip) * a).mean()
    v, v0, R = new_v[REAL], value[REAL], ret[REAL]
    vl = 0.5 * np.maximum((v - R) ** 2, (v0 + np.clip(v - v0, -clip, clip) - R) ** 2).mean()
    expected = pg + vf * vl - ec * ent[REAL].mean()
    np.testing.assert_allclose(float(stats["policy_loss"]), pg, rtol=1e-5)
    np.testing.assert_allclose(float(stats["value_loss"]), vl, rtol=1e-5)
    np.testing.assert_allclose(float(loss), expected, rtol=1e-5)
    np.testing.assert_allclose(float(stats["clip_frac"]), np.mean(np.abs(ratio - 1) > clip), rtol=1e-6)
    kl = np.mean(ratio - 1 - np.log(ratio))
    np.testing.assert_allclose(float(stats["approx_kl"]), kl, rtol=1e-4)


def test_reinforce_loss_matches_hand_computation():
    logp = np.array([[-1.0, -0.5, 7.0], [-2.0, 7.0, 7.0]])
    ret = np.array([[1.0, -1.0, 50.0], [0.5, 50.0, 50.0]])
    ent = np.array([[0.3, 0.1, 9.0], [0.2, 9.0, 9.0]])
    loss, stats = reinforce_loss(tf.constant(logp, tf.float32), tf.constant(ent, tf.float32), batch(ret=ret), 0.01)
    pg = -(logp[REAL] * ret[REAL]).mean()
    np.testing.assert_allclose(float(stats["policy_loss"]), pg, rtol=1e-6)
    np.testing.assert_allclose(float(loss), pg - 0.01 * ent[REAL].mean(), rtol=1e-6)


def test_minibatches_cover_every_sequence_once_per_epoch_with_padding_spread_thin():
    from derl_rnn.algs.ppo import minibatch_indices, round_up

    assert [round_up(n) for n in (3, 8, 9, 15, 17, 33, 64, 65, 1000)] == [4, 8, 12, 16, 20, 40, 64, 80, 1024]
    assert len({round_up(n) for n in range(8, 12)}) == 2  # L > 1: a drifting count meets few shapes
    rng = np.random.default_rng(0)
    for n, m in [(2048, 32), (343, 32), (70, 4), (5, 8)]:
        idx = minibatch_indices(n, m, 3, rng)
        assert idx.shape[0] == 3 * m
        for epoch in idx.reshape(3, -1):
            real = epoch[epoch < n]
            assert sorted(real) == list(range(n))  # whole sequences, each exactly once
        fill = (idx == n).sum(1)
        assert fill.max() <= max(1, -(-fill.sum() // (3 * m)))  # the fill is spread evenly
    assert (minibatch_indices(2048, 32, 1, rng) < 2048).all()  # the default rollout needs none


def test_loss_inputs_of_the_wrong_shape_are_refused_not_broadcast():
    """An (S, L, 1) value against (S, L) targets would broadcast to (S, L, L) without an error."""
    import pytest

    ones = np.ones(MASK.shape, np.float32)
    b = batch(logp=ones, adv=ones, value=ones, ret=ones)
    with pytest.raises(ValueError, match=r"values has shape \(2, 3, 1\)"):
        ppo_loss(tf.constant(ones), tf.constant(ones), tf.constant(ones[..., None]), b, 0.2, 0.5, 0.0)
    with pytest.raises(ValueError, match="logp has shape"):
        reinforce_loss(tf.constant(ones[:, :2]), tf.constant(ones), b, 0.0)
