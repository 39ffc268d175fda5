"""Centred LTC cell (kind "ltc"): an LTC whose neurons rest at 0 and can swing both ways.

    dx_i/dt = (e_i - x_i) / tau_i + f_i (A_i - x_i),
    f_i = sigmoid(sum_j W_in_ij I_j + sum_j W_rec_ij x_j + mu_i)

It is the report's LTC of ``ltc.py`` with a learned resting potential e_i in its leak and
another initialisation:

- e_i = -tau_i sigmoid(mu_i) A_i at the start, so a neuron whose synapses sit at
  their resting opening rests at x_i = 0, and inputs push it up or down, as a tanh
  unit's state moves. The plain LTC's neuron rests at f A / (1/tau + f), about A/3,
  and can only move between 0 and A_i: one sign per neuron.
- A_i = +-``reversal`` (2.5 by default) with a random sign: every neuron has the same
  gain; U(-1, 1) leaves the neurons with a small |A_i| nearly dead.
- tau_i log-uniform over ``tau_range`` ([1, 10] env steps by default at dt = 1):
  time constants spread over an order of magnitude, so some neurons hold a signal
  for several steps.

The decay rate 1/tau_i + f_i stays positive for any weights, as the LTC's.
Semi-implicit step: x <- (x + h (f A + e / tau)) / (1 + h (1/tau + f)), the cell's ``--solver auto``
at 3 sub-steps.

A ``wiring`` (``cells/wiring.py``'s arguments, as for the synaptic LTC) keeps W_in and W_rec to
its synapses (the absent ones start at 0 and get no gradient) and makes the motor neurons
0 .. motor-1 the cell's outputs. Its polarities do not apply: this LTC has one reversal
potential per neuron, not one per synapse, and its weights take either sign.
experiments/DECISIONS.md ("Which LTC `--policy ltc` should be") compares it with the report's LTC
on the masked cart-pole.
"""

import math

import keras
import tensorflow as tf

from derl_rnn.cells.ltc import LTCCell
from derl_rnn.cells.ode import Params, softplus_inverse
from derl_rnn.cells.wiring import make_wiring, motor_count


@keras.saving.register_keras_serializable(package="derl_rnn")
class CentredLTCCell(LTCCell):
    """LTC with a resting potential per neuron, initialised so that the state starts centred."""

    # the fused step at 3 sub-steps learns as rk4 x 6 does and trains at the GRU's rate
    # (experiments/DECISIONS.md, "The LTC's solver for speed")
    auto_solver, auto_unfolds = "semi_implicit", 3

    def __init__(
        self, units: int, reversal: float = 2.5, tau_range: tuple = (1.0, 10.0), wiring: dict | None = None, **kwargs
    ) -> None:
        super().__init__(units, **kwargs)
        self.wiring, self.masks = None if wiring is None else dict(wiring), None
        self.output_size = motor_count(self.units, self.wiring)
        if self.activation != "sigmoid":
            raise ValueError("the centred LTC uses the sigmoid synapse")
        low, high = (float(t) for t in tau_range)
        if not (reversal > 0 and 0 < low <= high):
            raise ValueError(f"reversal must be > 0 and tau_range 0 < low <= high, got {reversal}, {tau_range}")
        self.reversal_magnitude, self.tau_range = float(reversal), (low, high)

    def get_config(self) -> dict:
        return {
            **super().get_config(),
            "reversal": self.reversal_magnitude,
            "tau_range": self.tau_range,
            "wiring": self.wiring,
        }

    def build(self, input_shape) -> None:
        super().build(input_shape)
        low, high = (math.log(t) for t in self.tau_range)
        tau = tf.exp(keras.random.uniform((self.units,), low, high))
        self.tau_raw.assign(softplus_inverse(tau))
        self.reversal.assign(self.reversal_magnitude * tf.sign(keras.random.uniform((self.units,), -1.0, 1.0)))
        self.rest = self.add_weight(shape=(self.units,), initializer="zeros", name="rest")
        self.rest.assign(-self.tau * tf.sigmoid(self.bias) * self.reversal)
        if self.wiring is not None:
            sensory, adjacency = make_wiring(self.units, int(input_shape[-1]), **self.wiring).masks(self.variable_dtype)
            self.masks = {"w_in": sensory, "w_rec": adjacency}
            for name, mask in self.masks.items():
                getattr(self, name).assign(getattr(self, name) * mask)

    def _wired(self, name: str) -> tf.Tensor:
        """W_in or W_rec as the wiring allows it (the mask in the product, so absent synapses get no gradient)."""
        value = tf.convert_to_tensor(getattr(self, name))
        return value if self.masks is None else value * self.masks[name]

    def drive(self, inputs: tf.Tensor) -> tf.Tensor:
        return tf.matmul(inputs, self._wired("w_in")) + self.bias

    def flow_params(self) -> list:
        _, *ltc = super().flow_params()
        return [self._wired("w_rec"), *ltc, self.rest / self.tau]  # e / tau, once per env step

    def call(self, inputs, states):
        x, new_states = super().call(inputs, states)
        return x[:, : self.output_size], new_states  # the motor neurons (all of them unwired)

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        *ltc, rest_rate = params
        return super().dynamics(x, u, ltc) + rest_rate

    def semi_implicit_step(self, x: tf.Tensor, u: tf.Tensor, params: Params, h: float) -> tf.Tensor:
        w_rec, inv_tau, reversal, rest_rate = params
        f = self._f(x, u, w_rec)
        return (x + h * (f * reversal + rest_rate)) / (1.0 + h * (inv_tau + f))
