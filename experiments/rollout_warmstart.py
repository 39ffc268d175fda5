"""Whether ``mujoco.rollout`` could step the MuJoCo batch in C with gymnasium's numbers.

The batch stepper (``derl_rnn/envs/mujoco_batch.py``) calls ``mj_step`` once per env from Python.
``mujoco.rollout`` steps every env in one C call from a state array, but a state array
(``mjSTATE_FULLPHYSICS``) leaves out the constraint solver's warm start (``qacc_warmstart``), and
``rollout`` does not return it. This script steps the same envs both ways with the same random
controls and prints the largest difference in qpos and qvel: once when each rollout call starts
from the warm start that ``mj_step`` left (taken from the ``mj_step`` twins, which a C stepper would
have to carry itself), once without it.

    python experiments/rollout_warmstart.py [--env InvertedPendulum-v5] [--envs 16] [--steps 200]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from mujoco import rollout

from derl_rnn.envs.make import make_env
from derl_rnn.envs.spec import EnvSpec


def largest_difference(env: str, num_envs: int, steps: int, warm_start: bool, seed: int = 0) -> float:
    """Max |qpos, qvel| difference between ``mj_step`` per env and ``rollout`` over ``steps`` env steps."""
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="InvertedPendulum-v5")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=200)
    a = p.parse_args(argv)
    for warm_start in (True, False):
        worst = largest_difference(a.env, a.envs, a.steps, warm_start)
        given = "given" if warm_start else "left out"
        print(f"{a.env}, {a.envs} envs, {a.steps} steps, warm start {given}: {worst:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
