"""Recurrent cells a policy can be built from, by name.

Every cell is a Keras layer usable as ``keras.layers.RNN(cell)``: it has a
``state_size``, an int ``output_size`` and ``call(inputs, states)`` returning
``(output, new_states)``. The policy flattens whatever state structure a cell
has into one vector, so any Keras RNN cell plugs in here.

The closed-form continuous-time cell (cfc) has no solver: it maps a state to the
state one env step of length ``dt`` later in one pass, so of the options below it
takes only dt and, like gru and lstm, ignores the rest.

The ODE cells (``config.ODE_CELLS``) integrate their ODE over one env
step of length ``dt`` as ``OdeOptions`` say: the solver (euler, rk4, semi_implicit
[LTC only], adaptive dopri), its sub-steps, and the gradient (bptt through the
solver, or the adjoint method, whose memory does not grow with the sub-steps).
The README's results compare their accuracy, speed and memory.

Of the LTCs, "ltc" is the centred LTC (``ltc_centred.py``), which remembers and holds what it
learns; "ltc_report" is the report's per-neuron LTC (``ltc.py``), "ltc_tanh" the same with the
report's tanh, "ltc_synaptic" Hasani et al.'s per-synapse LTC. Run folders from before the
centred LTC took the name "ltc" load with the equations they were trained with (``config.FORMAT_1_KINDS``).
"""

import dataclasses
import functools
from typing import Any

import keras

from derl_rnn.cells.cfc import CfCCell
from derl_rnn.cells.cfc_wired import WiredCfCCell
from derl_rnn.cells.ctrnn import CTRNNCell
from derl_rnn.cells.ltc import LTCCell
from derl_rnn.cells.ltc_centred import CentredLTCCell
from derl_rnn.cells.ltc_synaptic import SynapticLTCCell
from derl_rnn.cells.node import NeuralODECell, RNNODECell
from derl_rnn.cells.wiring import check_arguments
from derl_rnn.config import CELL_KINDS, WIRED_KINDS, OdeOptions, listing
from derl_rnn.config import ODE_CELLS as ODE_CELL_KINDS

ODE_CELLS = {
    "ltc": CentredLTCCell,
    "ltc_report": LTCCell,
    "ltc_tanh": functools.partial(LTCCell, activation="tanh"),
    "ltc_synaptic": SynapticLTCCell,
    "ctrnn": CTRNNCell,
    "node": NeuralODECell,
    "rnnode": RNNODECell,
}
if tuple(ODE_CELLS) != ODE_CELL_KINDS:  # config names the kinds for the command line; they must agree
    raise ImportError(f"cells implement {tuple(ODE_CELLS)}, config.ODE_CELLS names {ODE_CELL_KINDS}")

__all__ = [
    "CELL_KINDS",
    "ODE_CELLS",
    "make_cell",
    "CfCCell",
    "CentredLTCCell",
    "CTRNNCell",
    "LTCCell",
    "NeuralODECell",
    "RNNODECell",
    "SynapticLTCCell",
    "WiredCfCCell",
]


def make_cell(
    kind: str,
    units: int,
    ode: OdeOptions | None = None,
    name: str | None = None,
    wiring: dict | None = None,
    **overrides: Any,
) -> keras.layers.Layer:
    """Build the cell called ``kind`` with ``ode`` (default ``OdeOptions()``) and ``overrides`` of its
    fields; the options only matter to ODE cells (cfc takes dt), but are checked for every kind.
    ``name`` (Keras's layer name) makes its variables' paths, which checkpoints key on, stable.
    ``wiring`` (``cells.wiring.make_wiring``'s arguments) wires an LTC, a synaptic LTC or a CfC."""
    options = dataclasses.replace(ode or OdeOptions(), **overrides)
    wired = {}
    if wiring is not None:
        if kind not in WIRED_KINDS:
            raise ValueError(f"--wiring wires {listing(WIRED_KINDS)}, not {kind!r}")
        try:
            check_arguments(units, **wiring)
        except TypeError as e:  # an argument the wiring does not take
            args = {k: v for k, v in wiring.items() if k != "kind"}
            raise ValueError(f"--wiring-args {args} do not fit --wiring {wiring['kind']}: {e}") from None
        wired = {"wiring": wiring}
    if kind == "gru":
        return keras.layers.GRUCell(units, name=name)
    if kind == "lstm":
        return keras.layers.LSTMCell(units, name=name)
    if kind == "cfc":
        return (
            CfCCell(units, dt=options.dt, name=name)
            if wiring is None
            else WiredCfCCell(units, **wired, dt=options.dt, name=name)
        )
    if kind in ODE_CELLS:
        return ODE_CELLS[kind](units, name=name, **dataclasses.asdict(options), **wired)
    raise ValueError(f"unknown cell {kind!r}; choose from {', '.join(CELL_KINDS)}")
