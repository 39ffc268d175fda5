"""Continuous-time RNN cell (report eq. 4, Funahashi & Nakamura).

    dx/dt = -x / tau + tanh(W_in I + W_rec x + b)

tau = softplus(tau_raw) > 0 per neuron, initialised to 1 (one env step at dt=1).
The leak keeps x within tau of the origin (|x| <= tau in the long run), so the
flow is stable for any weights; explicit solvers need h / tau below about 2
(euler) or 2.8 (rk4), h = dt / unfolds.
"""

import math

import keras
import tensorflow as tf

from derl_rnn.cells.ode import OdeCell, Params

_SOFTPLUS_INV_1 = math.log(math.e - 1.0)  # softplus(x) = 1 at this x


@keras.saving.register_keras_serializable(package="derl_rnn")
class CTRNNCell(OdeCell):
    """Leaky tanh cell with a learned time constant per neuron."""

    def build(self, input_shape) -> None:
        super().build(input_shape)
        self.tau_raw = self.add_weight(
            shape=(self.units,), initializer=keras.initializers.Constant(_SOFTPLUS_INV_1), name="tau_raw"
        )

    @property
    def tau(self) -> tf.Tensor:
        """The time constants (> 0), for the solver and for plots of the cell."""
        return tf.nn.softplus(self.tau_raw)

    def flow_params(self) -> list:
        return super().flow_params() + [1.0 / self.tau]

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        w_rec, inv_tau = params
        return -x * inv_tau + tf.tanh(self.synapse(x, u, w_rec))
