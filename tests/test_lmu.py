"""The Legendre memory unit: its discretised delay system against hand-computed values, its memory
as a delay line, its step against numpy, and its gradients against finite differences."""

import keras
import numpy as np
import pytest
import tensorflow as tf

from derl_rnn.cells.lmu import LMUCell, legendre_delay, zero_order_hold
from derl_rnn.cells.make import make_cell
from tests.helpers import assert_keras_file_round_trip, directional_derivatives

N_IN, UNITS, BATCH, SEQ = 3, 5, 2, 4


def test_order_one_is_a_leak_held_exactly():
    """Order 1: theta dm/dt = -m + u, so over dt the hold gives exp(-dt/theta) and 1 - exp(-dt/theta)."""
    a, b = legendre_delay(1, 4.0)
    np.testing.assert_allclose(a, [[-0.25]])
    np.testing.assert_allclose(b, [0.25])
    a_bar, b_bar = zero_order_hold(a, b, 2.0)
    np.testing.assert_allclose((a_bar[0, 0], b_bar[0]), (np.exp(-0.5), 1 - np.exp(-0.5)), rtol=1e-12)


def test_the_matrices_of_order_three():
    """A_ij = (2i+1)(-1 if i < j else (-1)^(i-j+1)), B_i = (2i+1)(-1)^i, over theta."""
    a, b = legendre_delay(3, 2.0)
    np.testing.assert_allclose(a, np.array([[-1, -1, -1], [3, -3, -3], [-5, 5, -5]]) / 2.0)
    np.testing.assert_allclose(b, np.array([1, -3, 5]) / 2.0)


def test_the_memory_is_a_delay_line():
    """Fed u = x (encoder [1, 0, ...]), a slow sine: the alternating sum of m is u now, the plain sum
    u theta steps ago, and the cell's m is numpy's recursion."""
    order, theta, steps = 16, 20.0, 300
    cell = LMUCell(order, theta=theta)
    cell.build((None, 1))
    cell.encoder.assign(np.eye(1 + order, 1))
    u = np.sin(2 * np.pi * np.arange(steps) / 80.0)
    states = [tf.zeros((1, order)), tf.zeros((1, order))]
    m_np = np.zeros(order)
    for t in range(steps):
        _, states = cell(tf.constant([[u[t]]], tf.float32), states)
        m_np = cell.a_bar @ m_np + cell.b_bar * u[t]
        m = states[1].numpy()[0]
        np.testing.assert_allclose(m, m_np, atol=1e-4)
        if t >= 100:
            assert abs(((-1.0) ** np.arange(order)) @ m - u[t]) < 0.02
            assert abs(m.sum() - u[t - int(theta)]) < 0.05


def test_the_step_matches_numpy():
    keras.utils.set_random_seed(0)
    cell = LMUCell(UNITS, dt=0.5, dtype="float64")
    cell.build((None, N_IN))
    for v in cell.weights:  # e_m is zeros at first: nonzero here so that its term is checked too
        v.assign(np.random.default_rng(len(v.path)).normal(size=v.shape))
    rng = np.random.default_rng(1)
    x, h, m = rng.normal(size=(BATCH, N_IN)), rng.normal(size=(BATCH, UNITS)), rng.normal(size=(BATCH, UNITS))
    out, (h_new, m_new) = cell(x, [h, m])
    w = {v.name: v.numpy() for v in cell.weights}
    xh = np.concatenate([x, h], axis=1)
    u = xh @ w["encoder"] + m @ w["memory_encoder"]
    m_ref = m @ cell.a_bar.T + u * cell.b_bar
    h_ref = np.tanh(xh @ w["kernel"] + m_ref @ w["memory_kernel"])
    np.testing.assert_allclose(m_new, m_ref, rtol=1e-12)
    np.testing.assert_allclose(h_new, h_ref, rtol=1e-12)
    np.testing.assert_array_equal(out, h_new)


def lmu_loss_and_grads(cell, seq, x0):
    """A scalar loss of the outputs over the sequence, from the state [h, m] = split(x0)."""
    seq, x0 = tf.convert_to_tensor(seq), tf.convert_to_tensor(x0)
    rnn = keras.layers.RNN(cell, return_sequences=True, dtype=cell.dtype_policy)
    with tf.GradientTape() as tape:
        tape.watch([seq, x0])
        out = rnn(seq, initial_state=tf.split(x0, 2, axis=-1))
        probe = tf.reshape(tf.linspace(tf.constant(-1.0, out.dtype), 1.0, tf.size(out[0])), out.shape[1:])
        loss = tf.reduce_sum(out * probe)
    return loss, tape.gradient(loss, [seq, x0] + cell.trainable_variables)


def test_gradients_match_finite_differences():
    keras.utils.set_random_seed(0)
    cell = LMUCell(UNITS, dtype="float64")
    cell.build((None, N_IN))
    cell.memory_encoder.assign(np.random.default_rng(3).normal(size=(UNITS, 1)))
    rng = np.random.default_rng(1)
    seq, x0 = rng.normal(size=(BATCH, SEQ, N_IN)), rng.normal(size=(BATCH, 2 * UNITS))
    analytic, numeric = directional_derivatives(lmu_loss_and_grads, cell, seq, x0)
    assert abs(analytic - numeric) <= 1e-6 * abs(numeric), (analytic, numeric)


def test_make_cell_passes_dt_and_the_file_round_trips(tmp_path):
    cell = make_cell("lmu", UNITS, dt=0.25)
    assert (cell.dt, cell.theta, cell.state_size) == (0.25, 64.0, [UNITS, UNITS])
    seq = np.random.default_rng(0).normal(size=(BATCH, SEQ, N_IN)).astype(np.float32)
    assert_keras_file_round_trip(cell, seq, tmp_path)


@pytest.mark.parametrize("options,message", [(dict(dt=0), "dt"), (dict(theta=-1.0), "theta"), (dict(units=0), "units")])
def test_bad_values_raise(options, message):
    with pytest.raises(ValueError, match=message):
        LMUCell(**{"units": UNITS, **options})
