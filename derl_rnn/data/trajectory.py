"""Returns, advantages and masked fixed-length sequences from a (T, N) rollout.

Conventions: arrays are time-major (T, N). ``done = terminated | truncated``.
``next_values[t]`` is the value of the observation that follows step t in the
same episode: V(o_{t+1}) inside an episode and at the rollout's end, V(final
obs) when the episode was truncated, anything (ignored) when it terminated.
"""

from __future__ import annotations

import numpy as np


def next_values(
    values: np.ndarray, last_value: np.ndarray, done: np.ndarray, truncated: np.ndarray, final_values: np.ndarray
) -> np.ndarray:
    """V of the successor of every step: the next stored value, or the final obs's on truncation."""
    nxt = np.concatenate([values[1:], last_value[None]], axis=0)
    nxt = np.where(done, 0.0, nxt)
    return np.where(truncated, final_values, nxt).astype(np.float32)


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_vals: np.ndarray,
    terminated: np.ndarray,
    done: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation; returns (advantages, returns = advantages + values)."""
    delta = rewards + gamma * next_vals * (1.0 - terminated) - values
    adv = np.zeros_like(delta, dtype=np.float32)
    running = np.zeros(delta.shape[1], np.float32)
    for t in reversed(range(len(delta))):
        running = delta[t] + gamma * lam * (1.0 - done[t]) * running
        adv[t] = running
    return adv, adv + values


def discounted_returns(
    rewards: np.ndarray, next_vals: np.ndarray, terminated: np.ndarray, done: np.ndarray, gamma: float
) -> np.ndarray:
    """Monte-Carlo returns, bootstrapped from ``next_vals`` where an episode is cut but not terminated."""
    ret = np.zeros_like(rewards, dtype=np.float32)
    running = np.zeros(rewards.shape[1], np.float32)
    for t in reversed(range(len(rewards))):
        tail = np.where(done[t], next_vals[t] * (1.0 - terminated[t]), running)
        running = rewards[t] + gamma * tail
        ret[t] = running
    return ret


def _positions(done: np.ndarray) -> np.ndarray:
    """Steps since the episode began (or since the rollout began, for an episode already running)."""
    T = done.shape[0]
    start = np.zeros_like(done, dtype=bool)
    start[0] = True
    start[1:] = done[:-1]
    t = np.arange(T)[:, None]
    return t - np.maximum.accumulate(np.where(start, t, 0), axis=0)


def episode_ids(done: np.ndarray) -> np.ndarray:
    """A distinct id per (env, episode piece) in the rollout, shape (T, N)."""
    start = _positions(done) == 0
    order = np.cumsum(start.T.ravel()) - 1  # env-major numbering
    return order.reshape(start.T.shape).T


def standardize_per_episode(x: np.ndarray, ids: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(x - mean) / std within each episode, as the blog does with its returns."""
    i, v, w = ids.ravel(), x.ravel().astype(np.float64), valid.ravel().astype(np.float64)
    n = np.maximum(np.bincount(i, w), 1.0)
    mean = np.bincount(i, v * w) / n
    var = np.bincount(i, (v - mean[i]) ** 2 * w) / n
    return ((v - mean[i]) / (np.sqrt(var[i]) + 1e-8)).reshape(x.shape).astype(np.float32)


def cut_sequences(done: np.ndarray, valid: np.ndarray, seq_len: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cut every env's stream into windows of ``seq_len`` steps, across episode boundaries.

    Returns ``idx`` (S, L) of flat indices ``t * N + n`` into the rollout, ``mask`` (S, L), true
    on real steps (padding past the rollout's end, or where a step is not valid, points at index
    0), and ``restart`` (S, L): true at each window's first step and at each episode's first step
    inside it, where the training pass takes the stored inner state instead of carrying its own.
    Windows run env by env in time order; one without a valid step is left out. Every window has
    the same length, so the windows of a rollout are as many as its steps allow, whatever its
    episodes: the update's shapes never change and no window is padding at an episode's end.
    """
    T, N = done.shape
    t = np.arange(-(-T // seq_len) * seq_len)  # the stream's steps, padded to whole windows
    clipped = np.minimum(t, T - 1)
    first = np.ones_like(done, dtype=bool)
    first[1:] = done[:-1]
    flat = (clipped[None, :] * N + np.arange(N)[:, None]).reshape(-1, seq_len)
    mask = ((t < T)[None, :] & valid.T[:, clipped]).reshape(-1, seq_len)
    restart = (first.T[:, clipped] | (t % seq_len == 0)[None, :]).reshape(-1, seq_len)
    keep = mask.any(axis=1)
    return np.where(mask, flat, 0)[keep], mask[keep], restart[keep]
