"""Recurrent cells a policy can be built from, by name.

Every cell is a Keras layer usable as ``keras.layers.RNN(cell)``: it has a
``state_size``, an int ``output_size`` and ``call(inputs, states)`` returning
``(output, new_states)``. The policy flattens whatever state structure a cell
has into one vector, so any Keras RNN cell plugs in here.

The continuous-time cells (ltc, ctrnn, node, rnnode) integrate their ODE over
one env step of length ``dt`` with ``solver`` (euler, rk4, semi_implicit [ltc
only], dopri), ``unfolds`` sub-steps (dopri: its first step is dt/unfolds),
gradients by ``grad`` (bptt or adjoint) and, for dopri, tolerances rtol/atol.
Defaults: rk4, 6 unfolds, bptt, dt=1. At the initial weights rk4 x6 is within
about 1e-4 (from a zero state) to 1e-3 (from an N(0, 1) state) of the exact flow
per env step, its bptt gradient is exact for that map, and a 16-unit LTC policy
trains at about half a GRU policy's steps/s; the adjoint (O(1) memory in
unfolds) matches bptt to ~1e-5 with rk4 but is slower, and dopri costs 2-4x rk4.
euler and semi_implicit are 2-3x cheaper than rk4 but first order. Under
jit_compile=True every combination compiles except the backward pass of
dopri + bptt (``OdeOptions.xla_differentiable``).
"""
import functools

import keras

from derl_rnn.cells.ctrnn import CTRNNCell
from derl_rnn.cells.ltc import LTCCell
from derl_rnn.cells.node import NeuralODECell, RNNODECell
from derl_rnn.cells.ode import GRADS, SOLVERS, OdeOptions

ODE_CELLS = {"ltc": LTCCell, "ltc_tanh": functools.partial(LTCCell, activation="tanh"), "ctrnn": CTRNNCell,
             "node": NeuralODECell, "rnnode": RNNODECell}
CELL_KINDS = ("gru", "lstm") + tuple(ODE_CELLS)

__all__ = ["CELL_KINDS", "GRADS", "SOLVERS", "make_cell", "CTRNNCell", "LTCCell", "NeuralODECell", "RNNODECell"]


def make_cell(
    kind: str,
    units: int,
    solver: str = "rk4",
    unfolds: int = 6,
    grad: str = "bptt",
    rtol: float = 1e-3,
    atol: float = 1e-3,
    dt: float = 1.0,
) -> keras.layers.Layer:
    """Build the cell called ``kind``; the ODE options only matter to ODE cells.

    They are still checked for gru/lstm, so a bad flag fails on every policy.
    """
    options = OdeOptions(solver, unfolds, grad, rtol, atol, dt)
    if kind == "gru":
        return keras.layers.GRUCell(units)
    if kind == "lstm":
        return keras.layers.LSTMCell(units)
    if kind in ODE_CELLS:
        return ODE_CELLS[kind](units, **vars(options))
    raise ValueError(f"unknown cell {kind!r}; choose from {', '.join(CELL_KINDS)}")
