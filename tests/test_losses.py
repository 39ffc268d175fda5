"""PPO and REINFORCE losses on a tiny padded batch, and REINFORCE's targets, against numpy by hand."""

import numpy as np
import pytest
import tensorflow as tf

from derl_rnn.algs.ppo import ppo_loss
from derl_rnn.algs.reinforce import reinforce_loss
from derl_rnn.data.batches import SequenceBatch

MASK = np.array([[1, 1, 0], [1, 0, 0]], np.float32)
REAL = MASK > 0


def batch(**extra):
    zeros = tf.zeros(MASK.shape)
    return SequenceBatch(
        obs=zeros[..., None],
        action=zeros,
        state=zeros[..., None][..., :0],
        restart=zeros,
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
    adv = np.array([[1.0, -1.0, 50.0], [0.5, 50.0, 50.0]])
    ret = np.array([[-3.0, -2.0, 50.0], [-1.0, 50.0, 50.0]])
    values = np.array([[-2.0, -2.5, 9.0], [0.0, 9.0, 9.0]])
    ent = np.array([[0.3, 0.1, 9.0], [0.2, 9.0, 9.0]])
    t = lambda a: tf.constant(a, tf.float32)  # noqa: E731
    loss, stats = reinforce_loss(t(logp), t(ent), None, batch(adv=adv, ret=ret), 0.01)
    pg = -(logp[REAL] * adv[REAL]).mean()
    np.testing.assert_allclose(float(stats["policy_loss"]), pg, rtol=1e-6)
    np.testing.assert_allclose(float(loss), pg - 0.01 * ent[REAL].mean(), rtol=1e-6)
    assert "value_loss" not in stats  # no critic, no value loss to report
    # with a learned baseline: plus vf_coef x half the squared error to the returns, over real steps
    loss, stats = reinforce_loss(t(logp), t(ent), t(values), batch(adv=adv, ret=ret), 0.01, vf_coef=0.25)
    vl = 0.5 * ((values[REAL] - ret[REAL]) ** 2).mean()
    np.testing.assert_allclose(float(stats["value_loss"]), vl, rtol=1e-6)
    np.testing.assert_allclose(float(loss), pg + 0.25 * vl - 0.01 * ent[REAL].mean(), rtol=1e-6)


@pytest.mark.slow
def test_reinforce_with_a_critic_weighs_by_return_minus_value_and_learns_the_value():
    import tests.toy_envs  # noqa: F401  (registers the toy envs)
    from tests.helpers import trainer

    flags = ("--alg", "reinforce", "--env", "tests.toy_envs:Countdown-v0", "--num-envs", "2", "--units", "8")
    t = trainer(*flags, "--critic", "mlp", "--gamma", "0.5", "--norm-obs", "false", "--lr", "0.003")
    t.runner.reset(seed=0)
    ro = t.runner.collect(10, one_episode_each=True)  # episodes of 3 steps, reward 1 each
    targets = t.alg.targets(ro)
    G = np.array([1 + 0.5 + 0.25, 1 + 0.5, 1])[:, None].repeat(2, 1)
    np.testing.assert_allclose(targets["ret"], G, rtol=1e-6)
    x = G - ro.value
    np.testing.assert_allclose(targets["adv"], (x - x.mean(0)) / (x.std(0) + 1e-8), rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(targets["value"], ro.value)
    first = t.alg.update(t.alg.prepare(ro), 0.0, t.rng)
    for _ in range(60):
        t.runner.reset(seed=0)
        metrics = t.alg.update(t.alg.prepare(t.runner.collect(10, one_episode_each=True)), 0.0, t.rng)
    assert metrics["value_loss"] < 0.1 * first["value_loss"], (first, metrics)
    assert metrics["explained_variance"] > 0.9, metrics
    # without a critic the blog's weights: the returns standardised within each episode
    t = trainer(*flags, "--gamma", "0.5", "--norm-obs", "false")
    t.runner.reset(seed=0)
    targets = t.alg.targets(t.runner.collect(10, one_episode_each=True))
    np.testing.assert_allclose(targets["adv"], (G - G.mean(0)) / G.std(0), rtol=1e-4)
    assert "value" not in targets and "value_loss" not in t.alg.metrics


def test_minibatches_cover_every_sequence_once_per_epoch_with_padding_spread_thin():
    from derl_rnn.algs.ppo import minibatch_indices, minibatch_size, round_up

    assert [round_up(n) for n in (1, 3, 8, 9, 15, 17, 33, 64, 65, 1000)] == [1, 3, 8, 10, 16, 20, 40, 64, 80, 1024]
    assert len({round_up(n) for n in range(9, 13)}) == 2  # a count that drifts by a few meets few shapes
    rng = np.random.default_rng(0)
    for n, m in [(2048, 32), (343, 32), (70, 4), (5, 8)]:
        idx = minibatch_indices(n, m, 3, rng, minibatch_size(n, m))
        assert idx.shape[0] == 3 * m
        for epoch in idx.reshape(3, -1):
            real = epoch[epoch < n]
            assert sorted(real) == list(range(n))  # whole sequences, each exactly once
        fill = (idx == n).sum(1)
        assert fill.max() <= max(1, -(-fill.sum() // (3 * m)))  # the fill is spread evenly
    assert (minibatch_indices(2048, 32, 1, rng, minibatch_size(2048, 32)) < 2048).all()  # the default needs none


def test_a_smaller_last_rollout_reuses_the_compiled_shape_with_the_same_real_minibatches():
    from derl_rnn.algs.ppo import minibatch_indices
    from tests.helpers import trainer

    small, large = (minibatch_indices(31, 4, 2, np.random.default_rng(5), size) for size in (8, 32))
    assert [list(row[row < 31]) for row in small] == [list(row[row < 31]) for row in large]
    t = trainer("--env", "CartPole-v1", "--num-envs", "4", "--steps-per-env", "16", "--minibatches", "4")
    t.runner.reset(seed=0)
    shapes = []
    train = lambda arrays, perms: shapes.append((arrays["obs"].shape, perms.shape)) or tf.zeros(6)  # noqa: E731
    for steps in (16, 16, 5):  # the last one cut short, as by the budget
        t.alg.run_update(train, t.alg.prepare(t.runner.collect(steps)), 0.0, t.rng)
    assert len(set(shapes)) == 1, shapes


def test_loss_inputs_of_the_wrong_shape_are_refused_not_broadcast():
    """An (S, L, 1) value against (S, L) targets would broadcast to (S, L, L) without an error."""
    import pytest

    ones = np.ones(MASK.shape, np.float32)
    b = batch(logp=ones, adv=ones, value=ones, ret=ones)
    with pytest.raises(ValueError, match=r"values has shape \(2, 3, 1\)"):
        ppo_loss(tf.constant(ones), tf.constant(ones), tf.constant(ones[..., None]), b, 0.2, 0.5, 0.0)
    with pytest.raises(ValueError, match="logp has shape"):
        reinforce_loss(tf.constant(ones[:, :2]), tf.constant(ones), None, b, 0.0)
    with pytest.raises(ValueError, match="values has shape"):
        reinforce_loss(tf.constant(ones), tf.constant(ones), tf.constant(ones[..., None]), b, 0.0)
