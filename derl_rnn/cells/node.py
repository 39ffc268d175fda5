"""Neural ODE and RNN-ODE cells (report Table 1, eqs. 2-3, after Chen et al.).

Both integrate dx/dt = f(x, I) = tanh(W_in I + W_rec x + b) over each env step.
- RNN-ODE: x carries over from one env step to the next (recurrent).
- Neural ODE: not recurrent; every env step starts again from a learned
  projection of the input, x(0) = W_proj I + b_proj, ignoring the incoming state.
The flow is bounded (|dx/dt| < 1) but has no leak, so an RNN-ODE state can drift
by up to dt per env step.
"""

import keras
import tensorflow as tf

from derl_rnn.cells.ode import OdeCell, Params


@keras.saving.register_keras_serializable(package="derl_rnn")
class RNNODECell(OdeCell):
    """dx/dt = tanh(W_in I + W_rec x + b), state carried across env steps."""

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        (w_rec,) = params
        return tf.tanh(self.synapse(x, u, w_rec))


@keras.saving.register_keras_serializable(package="derl_rnn")
class NeuralODECell(RNNODECell):
    """The same flow, restarted from x(0) = W_proj I + b_proj at every env step."""

    def build(self, input_shape) -> None:
        super().build(input_shape)
        self.w_proj = self.add_weight(shape=(input_shape[-1], self.units), initializer="glorot_uniform", name="w_proj")
        self.b_proj = self.add_weight(shape=(self.units,), initializer="zeros", name="b_proj")

    def start_state(self, inputs: tf.Tensor, state: tf.Tensor) -> tf.Tensor:
        return tf.matmul(inputs, self.w_proj) + self.b_proj
