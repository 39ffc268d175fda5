"""The report's liquid time-constant cell (kinds "ltc_report" and "ltc_tanh"; report section 1.3, eq. 5).

    dx_i/dt = -x_i / tau_i + f_i (A_i - x_i),
    f_i = sigma(sum_j W_in_ij I_j + sum_j W_rec_ij x_j + mu_i)

tau_i = softplus(tau_raw_i) > 0, initialised to 1; A_i (the reversal potential,
"bias" in the report) is free, initialised U(-1, 1); mu is the shared ``bias``
weight. The effective decay rate is 1/tau_i + f_i.

sigma is Hasani et al.'s sigmoid by default (kind "ltc_report"): f_i in (0, 1), so the
decay rate stays positive and x_i is pulled towards f A / (1/tau + f), between 0
and A_i, for any weights. The report's tanh (kind "ltc_tanh") lets the rate turn
negative where f_i < -1/tau_i (possible once tau_i > 1), and there x_i grows
exponentially, which a policy cannot recover from. So kind "ltc_tanh" adds a unit
leak, as the RNN-ODE's:

    dx_i/dt = -x_i / tau_i - gamma x_i + tanh(...) (A_i - x_i),  gamma = 1,

whose decay rate 1/tau_i + gamma + f_i > 1/tau_i > 0 for any weights; it is the
report's equation with 1/tau_i replaced by 1/tau_i + 1 (time constants below one
env step at dt = 1), and the solvers below use that rate.

Semi-implicit step (Hasani et al.'s fused solver): x <- (x + h f A) / (1 + h (1/tau + f)).
Its denominator is >= 1 - h + h/tau > 0 for h <= 1, so it never divides by zero
at dt / unfolds <= 1; it is cheaper than rk4 (one f per sub-step) but only first order.
"""

import keras
import tensorflow as tf

from derl_rnn.cells.ctrnn import CTRNNCell
from derl_rnn.cells.ode import Params

ACTIVATIONS = {"sigmoid": tf.sigmoid, "tanh": tf.tanh}
TANH_LEAK = 1.0  # gamma: the tanh LTC's extra leak, which keeps its decay rate above 1/tau


@keras.saving.register_keras_serializable(package="derl_rnn")
class LTCCell(CTRNNCell):
    """LTC neuron layer; the only cell that also has the semi-implicit solver."""

    def __init__(self, units: int, activation: str = "sigmoid", **kwargs) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown LTC activation {activation!r}; choose from {', '.join(ACTIVATIONS)}")
        super().__init__(units, **kwargs)
        self.activation = activation

    def get_config(self) -> dict:
        return {**super().get_config(), "activation": self.activation}

    def _f(self, x: tf.Tensor, u: tf.Tensor, w_rec: tf.Tensor) -> tf.Tensor:
        return ACTIVATIONS[self.activation](self.synapse(x, u, w_rec))

    def build(self, input_shape) -> None:
        super().build(input_shape)
        self.reversal = self.add_weight(
            shape=(self.units,), initializer=keras.initializers.RandomUniform(-1.0, 1.0), name="reversal"
        )

    def flow_params(self) -> list:
        w_rec, inv_tau = super().flow_params()
        if self.activation == "tanh":
            inv_tau = inv_tau + TANH_LEAK
        return [w_rec, inv_tau, tf.convert_to_tensor(self.reversal)]

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        w_rec, inv_tau, reversal = params
        f = self._f(x, u, w_rec)
        return f * reversal - x * (inv_tau + f)  # = -x/tau + f (A - x), one op fewer

    def semi_implicit_step(self, x: tf.Tensor, u: tf.Tensor, params: Params, h: float) -> tf.Tensor:
        w_rec, inv_tau, reversal = params
        f = self._f(x, u, w_rec)
        return (x + h * f * reversal) / (1.0 + h * (inv_tau + f))
