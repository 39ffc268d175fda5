"""The MuJoCo cart-pole (InvertedPendulum-v5) with the report's reward: -2 on failure, else 1 - 0.2 u^2.

Each preset says how it was found; the README's results have the runs behind it.
"""

from typing import Any

_TASK: dict[str, Any] = dict(alg="ppo", env="InvertedPendulum-v5", reward="cartpole-report")

PRESETS: dict[str, dict[str, Any]] = {
    # The report's PPO settings (its DERL code); derl_rnn's PPO defaults for the rest: 2048-step rollouts,
    # 10 epochs x 32 minibatches, clip 0.2, Adam eps 1e-5, lr annealed to 0. Figs. 13 and 14 train with it.
    "cartpole-report": dict(_TASK, lr=2e-4, vf_coef=0.25, ent_coef=0.0, max_grad_norm=0.5),
    # Many small updates at a high, constant learning rate (a hand-driven search over rollout size,
    # minibatches, lr and its annealing; every candidate is a row of the README's results). LTC 16:
    # a mean length of 950 on the training curve within 30k steps in seeds 0-2 (4 of 5 with seeds 3-4).
    "cartpole-ltc-fast": dict(
        _TASK, policy="ltc", num_envs=4, steps_per_env=64, minibatches=4, lr=3e-3, anneal_lr=False, total_steps=30_000
    ),
    # The same shape for an MLP of 2x32 at lr 3e-3, 15k steps: the final policy holds every evaluation
    # episode to 1000 steps in 5 of 5 seeds (the training curve cannot show 950 by 15k: its 20 episodes
    # alone need 19k steps).
    "cartpole-mlp-fast": dict(
        _TASK,
        policy="mlp",
        units=32,
        num_envs=2,
        steps_per_env=128,
        minibatches=4,
        lr=3e-3,
        anneal_lr=False,
        total_steps=15_000,
    ),
}
