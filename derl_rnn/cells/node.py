"""Neural ODE and RNN-ODE cells (report Table 1, eqs. 2-3, after Chen et al.).

Both integrate a flow dx/dt = f(x, I) over each env step; W_in (glorot), W_rec (orthogonal)
and b (zeros) are the ``OdeCell`` synapse weights.

- Neural ODE: not recurrent. f = tanh(W_in I + W_rec x + b), |dx/dt| < 1, and every env
  step starts again from a learned projection of the input, x(0) = W_proj I + b_proj,
  ignoring the incoming state. W_proj and b_proj start at zero, so the initial output is
  the bounded flow alone, |x(dt)| < dt, and the linear path W_proj I grows only as far as
  training takes it (a large linear path at the start collapses the critic's value;
  experiments/RESULTS.md, "Every policy kind on the cart-pole").
- RNN-ODE: x carries over from one env step to the next, and f has a unit leak,
  f = tanh(W_in I + W_rec x + b) - gamma x with gamma = 1 fixed. Then
  |x_i| <= max(|x_i(0)|, 1/gamma) for any weights (dx_i/dt < 0 wherever x_i > 1/gamma), so
  from the zero state of an episode start |x_i| <= 1. Without the leak the state moves by
  up to dt per env step with nothing pulling it back, and saturates the tanh. This is the
  CT-RNN's flow with tau fixed at 1/gamma: the RNN-ODE has no learned time constant.
"""

import keras
import tensorflow as tf

from derl_rnn.cells.ode import OdeCell, Params

GAMMA = 1.0  # the RNN-ODE's leak rate per unit of cell time (one env step at dt=1)


@keras.saving.register_keras_serializable(package="derl_rnn")
class RNNODECell(OdeCell):
    """dx/dt = tanh(W_in I + W_rec x + b) - gamma x, state carried across env steps."""

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        (w_rec,) = params
        return tf.tanh(self.synapse(x, u, w_rec)) - GAMMA * x


@keras.saving.register_keras_serializable(package="derl_rnn")
class NeuralODECell(OdeCell):
    """dx/dt = tanh(W_in I + W_rec x + b), restarted from x(0) = W_proj I + b_proj at every env step."""

    def build(self, input_shape) -> None:
        super().build(input_shape)
        self.w_proj = self.add_weight(shape=(input_shape[-1], self.units), initializer="zeros", name="w_proj")
        self.b_proj = self.add_weight(shape=(self.units,), initializer="zeros", name="b_proj")

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        (w_rec,) = params
        return tf.tanh(self.synapse(x, u, w_rec))

    def start_state(self, inputs: tf.Tensor, state: tf.Tensor) -> tf.Tensor:
        return tf.matmul(inputs, self.w_proj) + self.b_proj
