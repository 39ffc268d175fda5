"""Returns, advantages and sequence cutting against values worked out by hand."""

import numpy as np

from derl_rnn.data import trajectory
from derl_rnn.data.batches import Rollout, SequenceBatch


def col(*xs):
    """A one-env (T, 1) column."""
    return np.array(xs, dtype=np.float32)[:, None]


def test_gae_by_hand_with_termination_and_truncation():
    # env 0: steps 0-1 end by termination at t=1; steps 2-3 run on past the rollout end
    r, v = col(1, 2, 3, 4), col(0.5, 0.25, 1.0, 2.0)
    term, trunc = col(0, 1, 0, 0), col(0, 0, 0, 0)
    done = term
    nxt = trajectory.next_values(v, np.array([10.0]), done > 0, trunc > 0, col(0, 0, 0, 0))
    np.testing.assert_allclose(nxt[:, 0], [0.25, 0.0, 2.0, 10.0])
    g, lam = 0.9, 0.5
    adv, ret = trajectory.gae(r, v, nxt, term, done, g, lam)
    d3 = 4 + g * 10 - 2.0
    d2 = 3 + g * 2.0 - 1.0
    d1 = 2 - 0.25
    d0 = 1 + g * 0.25 - 0.5
    expected = [d0 + g * lam * d1, d1, d2 + g * lam * d3, d3]
    np.testing.assert_allclose(adv[:, 0], expected, rtol=1e-6)
    np.testing.assert_allclose(ret[:, 0], np.array(expected) + v[:, 0], rtol=1e-6)


def test_truncation_bootstraps_from_final_observation_value():
    r, v = col(1, 1), col(0, 0)
    term, trunc = col(0, 0), col(1, 0)  # time limit at t=0, V(final obs) = 5
    done = trunc
    nxt = trajectory.next_values(v, np.array([7.0]), done > 0, trunc > 0, col(5, 0))
    np.testing.assert_allclose(nxt[:, 0], [5.0, 7.0])
    adv, _ = trajectory.gae(r, v, nxt, term, done, 0.5, 1.0)
    np.testing.assert_allclose(adv[:, 0], [1 + 0.5 * 5, 1 + 0.5 * 7])  # no leak across the cut
    # terminated at the same place: nothing to bootstrap
    nxt_t = trajectory.next_values(v, np.array([7.0]), done > 0, np.zeros_like(done) > 0, col(5, 0))
    adv_t, _ = trajectory.gae(r, v, nxt_t, done, done, 0.5, 1.0)
    np.testing.assert_allclose(adv_t[:, 0], [1.0, 1 + 0.5 * 7])


def test_monte_carlo_returns_by_hand():
    r = col(1, 2, 3, 4, 5)
    term = col(0, 1, 0, 0, 1)
    ret = trajectory.discounted_returns(r, np.zeros_like(r), term, term > 0, 0.5)
    np.testing.assert_allclose(ret[:, 0], [1 + 0.5 * 2, 2, 3 + 0.5 * 4 + 0.25 * 5, 4 + 0.5 * 5, 5])
    # a truncated episode bootstraps from next_vals when a critic provides one
    trunc = col(0, 0, 0, 0, 1)
    ret = trajectory.discounted_returns(r, col(0, 0, 0, 0, 8), col(0, 1, 0, 0, 0), (term + trunc) > 0, 0.5)
    assert ret[4, 0] == 5 + 0.5 * 8


def test_standardize_per_episode():
    done = np.array([[0], [1], [0], [0], [1]], bool)
    ids = trajectory.episode_ids(done)
    np.testing.assert_array_equal(ids[:, 0], [0, 0, 1, 1, 1])
    x = col(1, 3, 10, 20, 30)
    z = trajectory.standardize_per_episode(x, ids, np.ones_like(done))
    np.testing.assert_allclose(z[:, 0], [-1, 1, -1.2247449, 0, 1.2247449], rtol=1e-5)


def test_sequences_are_windows_across_episodes_restarting_at_each_episodes_first_step():
    # two envs, T=7, L=3. env0: episode ends at t=1, next one at t=6 (last step);
    # env1: one episode running over the whole rollout (longer than it)
    T, N, L = 7, 2, 3
    done = np.zeros((T, N), bool)
    done[1, 0] = done[6, 0] = True
    idx, mask, restart = trajectory.cut_sequences(done, np.ones((T, N), bool), L)
    flat = lambda t, n: t * N + n
    expected = [
        [flat(0, 0), flat(1, 0), flat(2, 0)],  # spans the end of the first episode
        [flat(3, 0), flat(4, 0), flat(5, 0)],
        [flat(6, 0), -1, -1],  # the rollout's end: padding
        [flat(0, 1), flat(1, 1), flat(2, 1)],
        [flat(3, 1), flat(4, 1), flat(5, 1)],
        [flat(6, 1), -1, -1],
    ]
    np.testing.assert_array_equal(np.where(mask, idx, -1), expected)
    assert mask.sum() == T * N  # every real step exactly once, padding never counts
    assert (idx[~mask] == 0).all()
    # the stored state is taken at each window's first step and at t=2, env0's second episode's first
    np.testing.assert_array_equal(restart & mask, [[1, 0, 1], [1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]])


def test_sequences_drop_invalid_tail_steps():
    done = np.array([[0], [1], [0], [0]], bool)
    valid = np.array([[1], [1], [0], [0]], bool)
    idx, mask, _ = trajectory.cut_sequences(done, valid, 4)
    np.testing.assert_array_equal(np.where(mask, idx, -1), [[0, 1, -1, -1]])
    idx, mask, _ = trajectory.cut_sequences(done, valid, 2)  # a window of no valid step is left out
    np.testing.assert_array_equal(np.where(mask, idx, -1), [[0, 1]])


def test_gathered_batch_takes_each_steps_stored_state_and_restarts():
    T, N = 4, 1
    done = np.array([[0], [1], [0], [0]], bool)
    state = np.arange(T * N * 2, dtype=np.float32).reshape(T, N, 2)
    zeros = np.zeros((T, N), np.float32)
    obs = np.arange(T, dtype=np.float32).reshape(T, N, 1)
    rollout = Rollout(
        obs=obs,
        state=state,
        action=zeros,
        logp=zeros,
        value=zeros,
        reward=zeros,
        terminated=done,
        truncated=np.zeros_like(done),
        final_value=zeros,
        valid=np.ones_like(done),
        last_value=np.zeros(N, np.float32),
    )
    batch = SequenceBatch.gather(rollout, 3, ret=obs[..., 0] * 10)
    np.testing.assert_array_equal(batch.state, state[[[0, 1, 2], [3, 0, 0]], 0])
    np.testing.assert_array_equal(batch.restart, [[1, 0, 1], [1, 0, 0]])  # t=2 begins an episode
    np.testing.assert_array_equal(batch.obs[..., 0], [[0, 1, 2], [3, 0, 0]])
    np.testing.assert_array_equal(batch.ret, [[0, 10, 20], [30, 0, 0]])
    np.testing.assert_array_equal(batch.mask, [[1, 1, 1], [1, 0, 0]])
    assert len(batch) == 2 and set(batch.arrays()) == {"obs", "action", "mask", "state", "restart", "ret"}
