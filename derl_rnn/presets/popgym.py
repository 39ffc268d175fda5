"""POPGym's memory tasks (Morad et al. 2023; the ``popgym`` extra), the env given with ``--env``.

Found by the pilot of experiments/DECISIONS.md ("The preset `popgym`": two candidates, three envs,
the rule written before their runs) and frozen before the study that ``experiments/popgym_memory.py`` runs at it.
"""

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    # The package's PPO defaults (16 envs x 128 steps, 10 epochs x 32 minibatches, lr 3e-4 annealed),
    # sequences of 16 steps, and the previous action and reward observed, as the paper's previous action.
    "popgym": dict(alg="ppo", env="popgym:popgym-RepeatPreviousEasy-v0", seq_len=16, obs_extras=True),
}
