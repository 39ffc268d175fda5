"""The MuJoCo cart-pole (InvertedPendulum-v5) with the report's reward: -2 on failure, else 1 - 0.2 u^2.

Each preset says how it was found; the README's results have the runs behind it.
"""

from typing import Any

_TASK: dict[str, Any] = dict(alg="ppo", env="InvertedPendulum-v5", reward="cartpole-report")

PRESETS: dict[str, dict[str, Any]] = {
    # The report's PPO settings (its DERL code); derl_rnn's PPO defaults for the rest: 2048-step rollouts,
    # 10 epochs x 32 minibatches, clip 0.2, Adam eps 1e-5, lr annealed to 0. Figs. 13 and 14 train with it.
    "cartpole-report": dict(_TASK, lr=2e-4, vf_coef=0.25, ent_coef=0.0, max_grad_norm=0.5),
}
