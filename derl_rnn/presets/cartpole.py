"""The MuJoCo cart-pole (InvertedPendulum-v5) with the report's reward: -2 on failure, else 1 - 0.2 u^2.

Each preset says how it was found; the README's results have the runs behind it.
"""

from typing import Any

_TASK: dict[str, Any] = dict(alg="ppo", env="InvertedPendulum-v5", reward="cartpole-report")

PRESETS: dict[str, dict[str, Any]] = {
    # The report's PPO settings (its DERL code); derl_rnn's PPO defaults for the rest: 2048-step rollouts,
    # 10 epochs x 32 minibatches, clip 0.2, Adam eps 1e-5, lr annealed to 0. Figs. 13 and 14 train with it.
    "cartpole-report": dict(_TASK, lr=2e-4, vf_coef=0.25, ent_coef=0.0, max_grad_norm=0.5),
    # Many small updates at a high, constant learning rate, for the report's LTC 16 within 30k steps: found by a
    # hand-driven search over rollout size, minibatches, lr and its annealing, then checked on 5 seeds
    # (the README's results have every candidate and seed).
    "cartpole-ltc-fast": dict(
        _TASK,
        policy="ltc_report",
        num_envs=4,
        steps_per_env=64,
        minibatches=4,
        lr=3e-3,
        anneal_lr=False,
        total_steps=30_000,
    ),
    # The same shape for an MLP of 2x32 within 15k steps, judged by evaluation episodes of the final
    # policy: the training curve's 20 episodes of >= 950 steps would need 19k steps by themselves.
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
