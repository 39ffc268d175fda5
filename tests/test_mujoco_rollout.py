"""Why the MuJoCo batch (``derl_rnn/envs/backends/mujoco_batch.py``) calls ``mj_step`` once per env from Python
rather than stepping every env in one C call with ``mujoco.rollout``: a state array
(``mjSTATE_FULLPHYSICS``) leaves out the constraint solver's warm start (``qacc_warmstart``) and
``rollout`` does not return it, so a C stepper keeps gymnasium's numbers only if it carries each env's
warm start across calls itself."""

import mujoco
import numpy as np
from mujoco import rollout

from derl_rnn.envs.make import make_env
from derl_rnn.envs.spec import EnvSpec


def largest_difference(env: str, num_envs: int, steps: int, warm_start: bool, seed: int = 0) -> float:
    """Max |qpos, qvel| difference between ``mj_step`` per env and ``rollout`` over ``steps`` env steps,
    each ``rollout`` call started from the warm start its ``mj_step`` twin left, or without one."""
    probe = make_env(EnvSpec(env)).unwrapped
    model, skip, rng = probe.model, probe.frame_skip, np.random.default_rng(seed)
    twins = [mujoco.MjData(model) for _ in range(num_envs)]
    for d in twins:
        d.qpos[:] = probe.init_qpos + rng.uniform(-0.01, 0.01, model.nq)
        mujoco.mj_forward(model, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((num_envs, mujoco.mj_stateSize(model, spec)))
    for i, d in enumerate(twins):
        mujoco.mj_getState(model, d, state[i], spec)
    scratch, worst = mujoco.MjData(model), 0.0
    for _ in range(steps):
        warm = np.stack([d.qacc_warmstart for d in twins]) if warm_start else None
        controls = rng.uniform(-3, 3, (num_envs, model.nu))
        for d, u in zip(twins, controls):
            d.ctrl[:] = u
            mujoco.mj_step(model, d, nstep=skip)
        held = np.repeat(controls[:, None, :], skip, axis=1)  # each control held for the frame skip
        states, _ = rollout.rollout(model, scratch, state, held, nstep=skip, initial_warmstart=warm)
        state = states[:, -1]
        q = state[:, 1 : 1 + model.nq + model.nv]  # after the time: qpos, then qvel
        twin_q = np.stack([np.concatenate([d.qpos, d.qvel]) for d in twins])
        worst = max(worst, float(np.abs(q - twin_q).max()))
    probe.close()
    return worst


def test_mujoco_rollout_steps_as_mj_step_only_from_its_warm_start():
    assert largest_difference("InvertedPendulum-v5", 4, 50, warm_start=True) == 0
    assert largest_difference("InvertedPendulum-v5", 4, 50, warm_start=False) > 0
