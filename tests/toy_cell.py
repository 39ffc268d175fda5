"""A cell kind that derl_rnn does not ship, for the test that registering one is all it takes."""

import keras
from keras import ops


class LeakyCell(keras.layers.Layer):
    """h' = (1 - a) h + a tanh(W x + U h + b), with one learned leak a per neuron."""

    def __init__(self, units: int, **kwargs):
        super().__init__(**kwargs)
        self.units, self.state_size, self.output_size = units, units, units

    def build(self, input_shape):
        self.kernel = self.add_weight(shape=(input_shape[-1], self.units), name="kernel")
        self.recurrent = self.add_weight(shape=(self.units, self.units), name="recurrent", initializer="orthogonal")
        self.bias = self.add_weight(shape=(self.units,), name="bias", initializer="zeros")
        self.leak = self.add_weight(shape=(self.units,), name="leak", initializer="zeros")

    def call(self, inputs, states):
        h = states[0] if isinstance(states, (list, tuple)) else states
        a = ops.sigmoid(self.leak)
        new = (1 - a) * h + a * ops.tanh(inputs @ self.kernel + h @ self.recurrent + self.bias)
        return new, [new]
