"""The choice of the backend that steps a run's envs (``--vec-env``), above the backends
(``envs.backends``), which share only their interface (``envs.backends.base``):

- ``serial``: the envs stepped one after another in this process (``backends.serial``);
- ``async``: each env in a subprocess of its own, gymnasium's ``AsyncVectorEnv`` (``backends.subprocess``);
- ``envpool``: EnvPool's C++ envs (``backends.envpool``);
- ``mujoco``: the MuJoCo pendulums as one batch of ``MjData`` (``backends.mujoco_batch``).

Each is imported only when chosen: envpool and MuJoCo's batch need what the others do not.
"""

from __future__ import annotations

from derl_rnn.envs.backends.base import VecEnv
from derl_rnn.envs.spec import EnvSpec


def make_backend(spec: EnvSpec, num_envs: int) -> VecEnv:
    """``num_envs`` copies of ``spec``'s base env (``envs.make.make_base_env``), stepped by the backend
    ``spec.vec_env`` names."""
    if spec.vec_env == "mujoco":
        from derl_rnn.envs.backends.mujoco_batch import MujocoBatchEnvs

        return MujocoBatchEnvs(spec, num_envs)
    if spec.vec_env == "envpool":
        from derl_rnn.envs.backends.envpool import EnvPoolEnvs

        return EnvPoolEnvs(spec, num_envs)
    if spec.vec_env == "async":
        from derl_rnn.envs.backends.subprocess import SubprocessEnvs

        return SubprocessEnvs(spec, num_envs)
    from derl_rnn.envs.backends.serial import SerialEnvs

    return SerialEnvs(spec, num_envs)
