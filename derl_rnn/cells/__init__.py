"""Recurrent cells a policy can be built from, by name.

Every cell is a Keras layer usable as ``keras.layers.RNN(cell)``: it has a
``state_size``, an int ``output_size`` and ``call(inputs, states)`` returning
``(output, new_states)``. The policy flattens whatever state structure a cell
has into one vector, so any Keras RNN cell plugs in here.

The closed-form continuous-time cell (cfc) and the Legendre memory unit (lmu, whose
linear ODE is solved exactly over the step) have no solver: each maps a state to the
state one env step of length ``dt`` later in one pass, so of the options below they
take only dt and, like gru and lstm, ignore the rest.

The ODE cells (``ODE_CELLS``) integrate their ODE over one env step of length ``dt`` as their
constructor arguments say (``cells/ode.py``): the solver (euler, rk4, semi_implicit [LTC only],
adaptive dopri), its sub-steps, and the gradient (bptt through the solver, or the adjoint method,
whose memory does not grow with the sub-steps). The README's results compare their accuracy,
speed and memory.

Of the LTCs, "ltc" is the centred LTC (``ltc_centred.py``), which remembers and holds what it
learns; "ltc_report" is the report's per-neuron LTC (``ltc.py``), "ltc_tanh" the same with the
report's tanh, "ltc_synaptic" Hasani et al.'s per-synapse LTC.

The package needs TensorFlow and Keras only; ``derl_rnn.config`` names the same kinds, solvers and
wirings for the command line (``tests/test_cells.py`` checks that they agree).
"""

import functools
from typing import Any

import keras

from derl_rnn.cells.cfc import CfCCell
from derl_rnn.cells.cfc_wired import WiredCfCCell
from derl_rnn.cells.ctrnn import CTRNNCell
from derl_rnn.cells.lmu import LMUCell
from derl_rnn.cells.ltc import LTCCell
from derl_rnn.cells.ltc_centred import CentredLTCCell
from derl_rnn.cells.ltc_synaptic import SynapticLTCCell
from derl_rnn.cells.node import NeuralODECell, RNNODECell
from derl_rnn.cells.ode import GRADS, SOLVERS, resolve
from derl_rnn.cells.wiring import WIRINGS

ODE_CELLS = {
    "ltc": CentredLTCCell,
    "ltc_report": LTCCell,
    "ltc_tanh": functools.partial(LTCCell, activation="tanh"),
    "ltc_synaptic": SynapticLTCCell,
    "ctrnn": CTRNNCell,
    "node": NeuralODECell,
    "rnnode": RNNODECell,
}
CELL_KINDS = ("gru", "lstm", "cfc", "lmu", *ODE_CELLS)
WIRED_KINDS = ("ltc", "ltc_synaptic", "cfc")  # the kinds that take a ``wiring``

__all__ = [
    "CELL_KINDS",
    "GRADS",
    "ODE_CELLS",
    "SOLVERS",
    "WIRED_KINDS",
    "WIRINGS",
    "make_cell",
    "CfCCell",
    "CentredLTCCell",
    "CTRNNCell",
    "LMUCell",
    "LTCCell",
    "NeuralODECell",
    "RNNODECell",
    "SynapticLTCCell",
    "WiredCfCCell",
]


def make_cell(
    kind: str, units: int, name: str | None = None, wiring: dict | None = None, **options: Any
) -> keras.layers.Layer:
    """Build the cell called ``kind``. ``options`` are an ODE cell's solver, unfolds, grad, rtol, atol
    and dt (``OdeCell``'s arguments); cfc and lmu take dt, gru and lstm none, but they are checked for every
    kind. ``name`` (Keras's layer name) makes its variables' paths, which checkpoints key on, stable.
    ``wiring`` (``cells.wiring.make_wiring``'s arguments) wires an LTC, a synaptic LTC or a CfC."""
    checked = resolve(**options)
    wired = {}
    if wiring is not None:
        if kind not in WIRED_KINDS:
            raise ValueError(f"a wiring applies to {', '.join(WIRED_KINDS)}, not {kind!r}")
        wired = {"wiring": wiring}
    if kind == "gru":
        return keras.layers.GRUCell(units, name=name)
    if kind == "lstm":
        return keras.layers.LSTMCell(units, name=name)
    if kind == "cfc":
        return (
            CfCCell(units, dt=checked.dt, name=name)
            if wiring is None
            else WiredCfCCell(units, **wired, dt=checked.dt, name=name)
        )
    if kind == "lmu":
        return LMUCell(units, dt=checked.dt, name=name)
    if kind in ODE_CELLS:
        return ODE_CELLS[kind](units, name=name, **options, **wired)
    raise ValueError(f"unknown cell {kind!r}; choose from {', '.join(CELL_KINDS)}")
