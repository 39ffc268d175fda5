"""MiniGrid's memory task (the ``minigrid`` extra), at the settings with which a recurrent PPO solved
it; here no policy has learned it yet (experiments/README.md, MiniGrid's memory task).

The settings of the reference recurrent PPO "recurrent-ppo-truncated-bptt" (its
``configs/minigrid.yaml``): MemoryS9, a 3x3 view and the three navigation actions, 16 envs x 256
steps, 4 epochs x 8 minibatches, sequences of 8, a constant lr of 2e-4, entropy 0.001, and its
value-loss weight (0.25 on a squared error without our loss's 1/2, so 0.5 here).

The agent reads the view alone, as the reference does (no direction, no mission), and as numbers:
MiniGrid's symbolic view is a uint8 ``Box(0, 255)`` of object, colour and state codes of at most 10,
which an image encoder would scale by 1/255 as pixels, leaving the cue (a key's 5 against a ball's
6) too faint to learn from. Cast to float32 it is a Box that the running normalisation scales to
unit variance. The reference renders the view to 84x84 pixels instead, at about four times the
cost of a step and a CNN of 0.75 TFLOP per update.
"""

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    "minigrid-memory": dict(
        alg="ppo",
        env="minigrid:MiniGrid-MemoryS9-v0",
        env_kwargs={"agent_view_size": 3},
        env_wrappers=[
            "derl_rnn.envs.wrappers:NavigationActions",
            "minigrid.wrappers:ImgObsWrapper",
            {"gymnasium.wrappers:DtypeObservation": {"dtype": "float32"}},
        ],
        policy="gru",
        units=256,
        seq_len=8,
        num_envs=16,
        steps_per_env=256,
        epochs=4,
        minibatches=8,
        lr=2e-4,
        anneal_lr=False,
        ent_coef=0.001,
        vf_coef=0.5,
        norm_reward=False,
        total_steps=2_000_896,
    ),
}
