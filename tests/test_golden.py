"""One PPO update on a fixed batch against stored numbers: weights and losses after it.

A refactor that changes what the update computes (the loss, the masking, the minibatch
order, the gradient clipping) fails here even when every other test still passes. If a
change of the numbers is intended, regenerate the file and say why in the commit:

    python -m tests.test_golden --write
"""

import os
import sys

import gymnasium as gym
import keras
import numpy as np

from derl_rnn.algs.ppo import PPO
from derl_rnn.config import PPOConfig
from derl_rnn.data.batches import SequenceBatch
from derl_rnn.data.spaces import ObsPart
from derl_rnn.policy import ActorCritic

GOLDEN = os.path.join(os.path.dirname(__file__), "golden", "ppo_update.npz")
S, L, OBS = 6, 4, 3


def one_update() -> dict[str, np.ndarray]:
    """A GRU actor-critic, a padded batch of sequences, one update of 2 epochs x 2 minibatches."""
    keras.utils.set_random_seed(0)
    cfg = PPOConfig(policy="gru", units=8, seq_len=L, epochs=2, minibatches=2, lr=1e-2)
    obs = ObsPart("box", (OBS,), np.dtype(np.float32))
    policy = ActorCritic(obs, gym.spaces.Box(-1, 1, (2,)), "gru", "gru", cfg.units)
    rng = np.random.default_rng(0)
    lengths = np.array([4, 4, 3, 2, 4, 1])
    mask = (np.arange(L)[None] < lengths[:, None]).astype(np.float32)
    f32 = lambda *shape: rng.normal(size=shape).astype(np.float32)  # noqa: E731
    batch = SequenceBatch(
        obs=f32(S, L, OBS) * mask[..., None],
        action=f32(S, L, 2),
        mask=mask,
        state=np.repeat(f32(S, 1, policy.state_size) * 0.5, L, axis=1),  # read at the first step alone
        restart=np.eye(1, L, dtype=np.float32).repeat(S, 0),
        ret=f32(S, L),
        logp=f32(S, L) - 2.0,
        value=f32(S, L),
        adv=f32(S, L),
    )
    alg = PPO(policy, cfg)
    metrics = alg.update(batch, 0.25, np.random.default_rng(1))
    out = {f"weight/{i}": v.numpy() for i, v in enumerate(policy.weights)}
    out.update({f"metric/{k}": np.float64(v) for k, v in metrics.items()})
    return out


def test_one_ppo_update_gives_the_stored_weights_and_losses():
    expected = dict(np.load(GOLDEN))
    got = one_update()
    assert sorted(got) == sorted(expected)
    for key, value in expected.items():
        np.testing.assert_allclose(got[key], value, rtol=1e-4, atol=1e-6, err_msg=key)


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    np.savez(GOLDEN, **one_update())
    print(f"wrote {GOLDEN}")
