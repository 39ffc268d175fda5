"""Small configs, runners and checks shared by the tests."""

import os

import keras
import numpy as np
import pytest
import tensorflow as tf

from derl_rnn.cli import parse_config
from derl_rnn.config import TrainConfig
from derl_rnn.run_files.run_folder import write_config, write_spaces
from derl_rnn.trainer import Trainer
from derl_rnn.trainers import trainer_class


def requires_extra(extra: str, module: str):
    """``module``, or a skip that names the setup.py extra which installs it."""
    return pytest.importorskip(module, reason=f"needs the extra '{extra}' (pip install -e \".[{extra}]\")")


def config(*flags: str) -> TrainConfig:
    return parse_config(list(flags))[0]


def trainer(*flags: str, run_dir: str = "/nonexistent") -> Trainer:
    cfg = config(*flags)
    return trainer_class(cfg)(cfg, run_dir)


def saved_run(run_dir, *flags: str, edit=None) -> str:
    """A run folder (one env) from a freshly built, untrained policy, as a run's start writes it;
    ``edit(trainer)`` may set its weights and statistics before the checkpoint is written."""
    t = trainer("--num-envs", "1", *flags, run_dir=str(run_dir))
    if edit:
        edit(t)
    os.makedirs(run_dir, exist_ok=True)
    write_config(t.cfg, str(run_dir))
    write_spaces(str(run_dir), t.envs.single_observation_space, t.envs.single_action_space)
    t.save()
    return str(run_dir)


def np_integrate(flow, x, solver: str, unfolds: int, dt: float, implicit) -> np.ndarray:
    """One env step of ``dx/dt = flow(x)`` in numpy: ``unfolds`` sub-steps of euler or rk4, or of
    ``implicit(x, h)`` (the cell's semi-implicit step); dopri: fine rk4, as the exact solution."""
    if solver == "dopri":
        solver, unfolds = "rk4", 2000
    h = dt / unfolds
    for _ in range(unfolds):
        if solver == "euler":
            x = x + h * flow(x)
        elif solver == "rk4":
            k1 = flow(x)
            k2 = flow(x + h / 2 * k1)
            k3 = flow(x + h / 2 * k2)
            k4 = flow(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            x = implicit(x, h)
    return x


def assert_keras_file_round_trip(cell, seq: np.ndarray, folder) -> None:
    """A model with RNN(cell) saved to .keras loads with the cell's options and gives identical outputs."""
    model = keras.Sequential(
        [keras.Input(seq.shape[1:]), keras.layers.RNN(cell, return_sequences=True), keras.layers.Dense(2)]
    )
    model.save(folder / "m.keras")
    loaded = keras.saving.load_model(folder / "m.keras")
    assert loaded.layers[0].cell.get_config() == cell.get_config()
    np.testing.assert_array_equal(loaded(seq).numpy(), model(seq).numpy())


def directional_derivatives(loss_and_grads, cell, seq, x0, eps: float = 1e-6) -> tuple[float, float]:
    """(analytic, central-difference) derivative of the loss along one random direction in
    (inputs, initial state, every trainable weight); ``loss_and_grads(cell, seq, x0)`` returns
    (loss, gradients of seq, x0 and the cell's trainable variables, in that order)."""
    _, grads = loss_and_grads(cell, seq, x0)
    assert all(g is not None for g in grads)
    rng = np.random.default_rng(2)
    dirs = [rng.normal(size=g.shape) for g in grads]
    analytic = sum(float(np.sum(g.numpy() * d)) for g, d in zip(grads, dirs))
    originals = [v.numpy() for v in cell.trainable_variables]

    def shifted(sign):
        for v, w, d in zip(cell.trainable_variables, originals, dirs[2:]):
            v.assign(w + sign * eps * d)
        return float(loss_and_grads(cell, seq + sign * eps * dirs[0], x0 + sign * eps * dirs[1])[0])

    numeric = (shifted(1) - shifted(-1)) / (2 * eps)
    for v, w in zip(cell.trainable_variables, originals):
        v.assign(w)
    return analytic, numeric


def loss_and_grads(cell, seq, x0):
    """A scalar loss of a 3-step sequence and its gradient wrt inputs, x0 and weights."""
    seq, x0 = tf.convert_to_tensor(seq), tf.convert_to_tensor(x0)
    rnn = keras.layers.RNN(cell, return_sequences=True, dtype=cell.dtype_policy)
    with tf.GradientTape() as tape:
        tape.watch([seq, x0])
        out = rnn(seq, initial_state=[x0])
        probe = tf.reshape(tf.linspace(tf.constant(-1.0, out.dtype), 1.0, tf.size(out[0])), out.shape[1:])
        loss = tf.reduce_sum(out * probe)
    # zero, not None, for the state a Neural ODE ignores
    grads = tape.gradient(
        loss, [seq, x0] + cell.trainable_variables, unconnected_gradients=tf.UnconnectedGradients.ZERO
    )
    return loss, grads


def assert_sequences_replay_the_rollout(t: Trainer, steps: int = 40) -> None:
    """The training pass over the windows gives the log-probs and values the rollout recorded:
    stored states, restarts at episode starts, cutting and padding all agree."""
    from derl_rnn.algs.algorithm import policy_terms

    t.runner.reset(seed=0)
    ro = t.runner.collect(steps)
    assert ro.terminated.sum() >= 2, "the check needs episodes that end inside the rollout"
    batch = t.alg.prepare(ro)
    logp, _, values = policy_terms(t.policy, batch)
    m = batch.mask > 0
    np.testing.assert_allclose(logp.numpy()[m], batch.logp[m], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(values.numpy()[m], batch.value[m], rtol=1e-5, atol=1e-5)
