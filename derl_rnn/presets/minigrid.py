"""MiniGrid's memory task (the ``minigrid`` extra): MemoryS9 with a 3x3 view and the three
navigation actions, at the settings of the reference recurrent PPO that solved it, with its model,
and with the view one-hot (experiments/DECISIONS.md, "When the preset's view becomes one-hot").

The settings of "recurrent-ppo-truncated-bptt" (its ``configs/minigrid.yaml``): 16 envs x 256
steps, 4 epochs x 8 minibatches, sequences of 8, a constant lr of 2e-4, entropy 0.001, and its
value-loss weight (0.25 on a squared error without our loss's 1/2, so 0.5 here). Its model: the
value a head on the policy's core (``critic="shared"``) and ReLU layers of 512 between the core and
each head, which supply the product that the choice needs (the twin is the XOR of the cue kept and
the object ahead; a readout linear in both gets no first-order gradient to keep the cue).

The agent reads the view alone, as the reference does (no direction, no mission), one-hot
(``OneHotPartialObsWrapper``: a bit per object type, colour and state in each cell) and as floats,
so the running normalisation scales each bit: the cue's bit, off in most steps, comes out large,
where as codes a key (5) and a ball (6) differ by one in a single feature. The reference renders
the view to 84x84 pixels instead, a CNN's cost per step.
"""

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    "minigrid-memory": dict(
        alg="ppo",
        env="minigrid:MiniGrid-MemoryS9-v0",
        env_kwargs={"agent_view_size": 3},
        env_wrappers=[
            "derl_rnn.envs.wrappers:NavigationActions",
            "minigrid.wrappers:OneHotPartialObsWrapper",
            "minigrid.wrappers:ImgObsWrapper",
            {"gymnasium.wrappers:DtypeObservation": {"dtype": "float32"}},
        ],
        policy="gru",
        units=256,
        critic="shared",
        head_units=[512, 512],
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
        threads=2,  # its GRU 256 and layers of 512 update faster on two threads (update_vs_jax.py --minigrid)
    ),
}
