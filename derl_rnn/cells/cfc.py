"""Closed-form continuous-time cell (CfC, Hasani et al. 2022, Nature Machine Intelligence).

    z    = backbone([I, x])                  (L Dense layers of width B, lecun tanh
                                              1.7159 tanh(0.666 v); L = 0: z = [I, x])
    ff1  = tanh(W1 z + b1),  ff2 = tanh(W2 z + b2)
    t_a  = Wa z + ba,        t_b = Wb z + bb
    gate = sigmoid(-t_a * t + t_b)           t = ``dt``, the elapsed time of one env step
    x'   = ff1 * (1 - gate) + gate * ff2     (mode "default", the paper's CfC)
    x'   = ff1 + gate * ff2                  (mode "no_gate")
    x'   = A - A exp(-t (|w_tau| + |f|)) f,  f = W1 z + b1, no tanh   (mode "pure")

No solver: x' is the closed-form state after t, so one env step costs one pass of
small Dense layers (the ODE options do not apply; ``make_cell`` passes only dt).
Output = state = x'. All kernels glorot-uniform, biases 0, A = 1, w_tau = 0, no
constraints (the abs in "pure" keeps its rate positive), as ncps initialises them.
A ``mask`` (0/1, rows [I, x], columns the units; no backbone) multiplies W1 and W2,
not Wa and Wb, as ncps's sparse CfC does: ``cfc_wired.py`` builds wired layers of it.

The paper's x(t) = sigma(-f t) g + (1 - sigma(-f t)) h is this with f = t_a,
g = ff2, h = ff1, plus ncps's offset t_b. Sign: sigmoid(-t_a t + t_b) follows the
paper, ncps.keras and ncps.tf; ncps.torch has sigmoid(+t_a t + t_b), the same
family with t_a negated (negate time_a's weights when porting from torch). The
tanh on ff1/ff2 is ncps.torch's; ncps.keras and ncps.tf leave them linear, the
authors' original TF code uses the lecun tanh. "pure" is ncps's version of the
paper's direct solution: it takes (x0 - A) as -A and f(I) for f(-I), so x enters
only through the backbone.
"""

import numbers

import keras
import numpy as np
from keras import ops

MODES = ("default", "no_gate", "pure")


def lecun_tanh(v):
    """LeCun's scaled tanh, the backbone activation ncps uses."""
    return 1.7159 * ops.tanh(0.666 * v)


def _glorot_blocks(blocks: int):
    """glorot_uniform drawn per (fan_in, units) block of a fused (fan_in, blocks * units) kernel,
    so each head starts as if it were its own Dense layer, as in ncps. One initializer per block:
    a Keras initializer draws the same values at every call."""

    def init(shape, dtype=None):
        fan_in, width = shape
        return ops.concatenate(
            [keras.initializers.GlorotUniform()((fan_in, width // blocks), dtype) for _ in range(blocks)], axis=-1
        )

    return init


def check_int(name: str, value, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
        raise ValueError(f"{name} must be an int >= {least}, got {value!r}")
    return int(value)


def check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value > 0:
        raise ValueError(f"{name} must be a number > 0, got {value!r}")
    return float(value)


@keras.saving.register_keras_serializable(package="derl_rnn")
class CfCCell(keras.layers.Layer):
    """CfC neuron layer; the heads ff1, ff2, t_a, t_b share one fused kernel (one matmul)."""

    # on ff1 and ff2; ncps.keras has none (tests/test_cfc.py matches it by setting the identity here)
    ff_activation = staticmethod(ops.tanh)

    def __init__(
        self,
        units: int,
        dt: float = 1.0,
        mode: str = "default",
        backbone_units=None,
        backbone_layers: int = 1,
        mask: np.ndarray | None = None,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.units = self.state_size = self.output_size = check_int("units", units, 1)
        self.dt = check_positive("dt", dt)
        if mode not in MODES:
            raise ValueError(f"unknown CfC mode {mode!r}; choose from {', '.join(MODES)}")
        self.mode = mode
        # One backbone layer as wide as the state (ncps: one of 128, sized for its sequence models):
        # a 64-unit cell on a 4-d observation then has 21k weights, 1.6x a 64-unit GRU, where 128 gives 3.1x.
        self.backbone_units = self.units if backbone_units is None else check_int("backbone_units", backbone_units, 1)
        self.backbone_layers = check_int("backbone_layers", backbone_layers, 0)
        if mask is not None and self.backbone_layers:
            raise ValueError("a masked CfC has no backbone (backbone_layers=0), as in ncps")
        self.synapse_mask = mask

    def _head_mask(self, width: int) -> np.ndarray | None:
        """The mask over the fused head kernel: W1 and W2 masked, Wa and Wb whole."""
        mask = self.synapse_mask
        if mask is None:
            return None
        if mask.shape != (width, self.units):
            raise ValueError(f"mask must be (inputs + units, units) = {(width, self.units)}, got {mask.shape}")
        whole = np.ones_like(mask)
        blocks = [mask] if self.mode == "pure" else [mask, mask, whole, whole]  # [ff1 | ff2 | t_a | t_b]
        # numpy, not a tensor: a constant inside each graph, which an ONNX export keeps as such
        return np.concatenate(blocks, axis=1).astype(self.compute_dtype)

    def build(self, input_shape) -> None:
        width = input_shape[-1] + self.units
        self.backbone = []
        for i in range(self.backbone_layers):
            layer = keras.layers.Dense(
                self.backbone_units, activation=lecun_tanh, name=f"{self.name}_backbone{i}", dtype=self.dtype_policy
            )
            layer.build((None, width))
            self.backbone.append(layer)
            width = self.backbone_units
        heads = 1 if self.mode == "pure" else 4  # [ff1 | ff2 | t_a | t_b]
        self.head_kernel = self.add_weight(
            shape=(width, heads * self.units), initializer=_glorot_blocks(heads), name="head_kernel"
        )
        self.head_bias = self.add_weight(shape=(heads * self.units,), initializer="zeros", name="head_bias")
        self.head_mask = self._head_mask(width)
        if self.head_mask is not None:  # absent synapses' weights: 0, and no gradient keeps them so
            self.head_kernel.assign(self.head_kernel * self.head_mask)
        if self.mode == "pure":
            self.w_tau = self.add_weight(shape=(self.units,), initializer="zeros", name="w_tau")
            self.amplitude = self.add_weight(shape=(self.units,), initializer="ones", name="amplitude")

    def call(self, inputs, states):
        state = states[0] if isinstance(states, (list, tuple)) else states
        z = ops.concatenate([inputs, state], axis=-1)
        for layer in self.backbone:
            z = layer(z)
        kernel = self.head_kernel if self.head_mask is None else self.head_kernel * self.head_mask
        pre = ops.matmul(z, kernel) + self.head_bias
        if self.mode == "pure":
            x = self.amplitude - self.amplitude * ops.exp(-self.dt * (ops.abs(self.w_tau) + ops.abs(pre))) * pre
            return x, [x]
        ff1, ff2, t_a, t_b = ops.split(pre, 4, axis=-1)
        ff1, ff2 = self.ff_activation(ff1), self.ff_activation(ff2)
        gate = ops.sigmoid(-t_a * self.dt + t_b)
        x = ff1 + gate * ff2 if self.mode == "no_gate" else ff1 * (1.0 - gate) + gate * ff2
        return x, [x]

    def get_initial_state(self, batch_size: int) -> list:
        return [ops.zeros((batch_size, self.units), dtype=self.compute_dtype)]

    def get_config(self) -> dict:
        return {
            **super().get_config(),
            "units": self.units,
            "dt": self.dt,
            "mode": self.mode,
            "backbone_units": self.backbone_units,
            "backbone_layers": self.backbone_layers,
        }
