"""Legendre Memory Unit (LMU; Voelker, Kajić & Eliasmith, NeurIPS 2019), POPGym's best model.

    u  = e_x x + e_h h + e_m m                  one scalar per step: what enters the memory
    theta dm/dt = A m + B u                     order d = units, the delay system below
    m' = Abar m + Bbar u                        zero-order hold over one env step of length dt
    h' = tanh(W_x x + W_h h + W_m m')           output = h'

    A_ij = (2i + 1) * (-1 if i < j else (-1)^(i - j + 1)),   B_i = (2i + 1) * (-1)^i

The linear ODE's state m holds the last theta time units of u in shifted Legendre polynomials:
u(t - r theta) ~= sum_i P_i(r) m_i, so the present input is sum_i (-1)^i m_i and the one theta ago
sum_i m_i. The hold is the exact solution of the ODE for u constant over the step (Abar, Bbar from
one matrix exponential), so there is no solver and no sub-step: like the CfC, the cell takes only
``dt``. theta is 64 in the cell's time, POPGym's; the window is 64 / dt env steps (``--cell-dt``).

As POPGym's LMU (its ``baselines/models/lmu.py``, after pytorch-lmu): A and B fixed, the memory as
large as the hidden state, e_x and e_h LeCun-uniform, e_m zeros, the W glorot-normal, no biases.
"""

import keras
import numpy as np
import tensorflow as tf
from keras import ops

from derl_rnn.cells.cfc import check_int, check_positive

THETA = 64.0


def legendre_delay(order: int, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """dm/dt = (A / theta) m + (B / theta) u of ``order``: (A / theta, B / theta), (order, order) and (order,)."""
    q = np.arange(order, dtype=np.float64)
    i, j = np.meshgrid(q, q, indexing="ij")
    rate = (2 * q + 1)[:, None] / theta
    a = rate * np.where(i < j, -1.0, (-1.0) ** (i - j + 1))
    return a, rate[:, 0] * (-1.0) ** q


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Abar, Bbar) of m' = Abar m + Bbar u: exp(dt [[A, B], [0, 0]]) = [[Abar, Bbar], [0, 1]]."""
    n = len(b)
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n] = a, b
    held = tf.linalg.expm(tf.constant(block * dt, tf.float64)).numpy()
    return held[:n, :n], held[:n, n]


@keras.saving.register_keras_serializable(package="derl_rnn")
class LMUCell(keras.layers.Layer):
    """LMU layer of ``units`` hidden neurons over a Legendre memory of order ``units``."""

    def __init__(self, units: int, dt: float = 1.0, theta: float = THETA, **kwargs) -> None:
        super().__init__(**kwargs)
        self.units = self.output_size = check_int("units", units, 1)
        self.state_size = [self.units, self.units]  # [h, m]
        self.dt, self.theta = check_positive("dt", dt), check_positive("theta", theta)
        self.a_bar, self.b_bar = zero_order_hold(*legendre_delay(self.units, self.theta), self.dt)

    def build(self, input_shape) -> None:
        # numpy constants (m @ Abar^T, u * Bbar): fixed inside each graph, never trained
        self.a_bar_t, self.b_bar_row = (c.astype(self.compute_dtype) for c in (self.a_bar.T, self.b_bar[None]))
        n, d = self.units, input_shape[-1]
        lecun, glorot = keras.initializers.LecunUniform(), keras.initializers.GlorotNormal()
        self.encoder = self.add_weight(shape=(d + n, 1), initializer=lecun, name="encoder")  # [e_x; e_h]
        self.memory_encoder = self.add_weight(shape=(n, 1), initializer="zeros", name="memory_encoder")
        self.kernel = self.add_weight(shape=(d + n, n), initializer=glorot, name="kernel")  # [W_x; W_h]
        self.memory_kernel = self.add_weight(shape=(n, n), initializer=glorot, name="memory_kernel")

    def call(self, inputs, states):
        h, m = states
        xh = ops.concatenate([inputs, h], axis=-1)
        u = ops.matmul(xh, self.encoder) + ops.matmul(m, self.memory_encoder)
        m = ops.matmul(m, self.a_bar_t) + u * self.b_bar_row
        h = ops.tanh(ops.matmul(xh, self.kernel) + ops.matmul(m, self.memory_kernel))
        return h, [h, m]

    def get_initial_state(self, batch_size: int) -> list:
        return [ops.zeros((batch_size, self.units), dtype=self.compute_dtype) for _ in range(2)]

    def get_config(self) -> dict:
        return {**super().get_config(), "units": self.units, "dt": self.dt, "theta": self.theta}
