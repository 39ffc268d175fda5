"""Every cell kind a policy can be built from, declared once, without TensorFlow.

The config reads its choices and its rules from here (which kinds take the ODE options, which
only ``dt``, which a wiring), so the command line checks a kind before TensorFlow loads; a cell's
class is imported only when ``cells.make.make_cell`` builds it. Adding a cell is its file and one line in
``KINDS`` (or ``register`` from your own code): it is then a ``--policy`` and a ``--critic``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

SOLVERS = ("auto", "euler", "rk4", "semi_implicit", "dopri")
GRADS = ("bptt", "adjoint")
DEFAULT_UNFOLDS = 6


@dataclasses.dataclass(frozen=True)
class CellKind:
    """How a kind is built: ``cls`` ("module:Class", a Keras RNN cell called as ``cls(units, name=...)``
    plus what follows), and which options it takes besides."""

    cls: str
    ode: bool = False  # integrates an ODE: takes the solver, unfolds, grad, rtol, atol and dt (``cells.ode``)
    dt: bool = False  # continuous-time without a solver: takes dt alone
    wired: str = ""  # "module:Class" that takes a ``wiring`` (the same class, or a wired twin); "" = none
    args: dict[str, Any] = dataclasses.field(default_factory=dict)  # fixed arguments of ``cls``


CENTRED_LTC = "derl_rnn.cells.ltc_centred:CentredLTCCell"
SYNAPTIC_LTC = "derl_rnn.cells.ltc_synaptic:SynapticLTCCell"
KINDS: dict[str, CellKind] = {
    "gru": CellKind("keras.layers:GRUCell"),
    "lstm": CellKind("keras.layers:LSTMCell"),
    "cfc": CellKind("derl_rnn.cells.cfc:CfCCell", dt=True, wired="derl_rnn.cells.cfc_wired:WiredCfCCell"),
    "lmu": CellKind("derl_rnn.cells.lmu:LMUCell", dt=True),
    # "ltc" is the centred LTC, which remembers and holds what it learns; "ltc_report" the report's
    # per-neuron LTC, "ltc_tanh" the same with the report's tanh; "ltc_synaptic" Hasani et al.'s
    "ltc": CellKind(CENTRED_LTC, ode=True, wired=CENTRED_LTC),
    "ltc_report": CellKind("derl_rnn.cells.ltc:LTCCell", ode=True),
    "ltc_tanh": CellKind("derl_rnn.cells.ltc:LTCCell", ode=True, args={"activation": "tanh"}),
    "ltc_synaptic": CellKind(SYNAPTIC_LTC, ode=True, wired=SYNAPTIC_LTC),
    "ctrnn": CellKind("derl_rnn.cells.ctrnn:CTRNNCell", ode=True),
    "node": CellKind("derl_rnn.cells.node:NeuralODECell", ode=True),
    "rnnode": CellKind("derl_rnn.cells.node:RNNODECell", ode=True),
}


def register(name: str, kind: CellKind) -> None:
    """Make ``name`` a cell kind, as a line in ``KINDS`` does; a name taken is refused."""
    if name in KINDS or name == "mlp":
        raise ValueError(f"cell kind {name!r} is taken")
    KINDS[name] = kind


def cell_kinds() -> tuple[str, ...]:
    return tuple(KINDS)


def policy_kinds() -> tuple[str, ...]:
    """What ``--policy`` takes: the MLP, which has no state, and every cell kind."""
    return ("mlp", *KINDS)


def ode_kinds() -> tuple[str, ...]:
    return tuple(k for k, c in KINDS.items() if c.ode)


def dt_kinds() -> tuple[str, ...]:
    return tuple(k for k, c in KINDS.items() if c.dt)


def wired_kinds() -> tuple[str, ...]:
    return tuple(k for k, c in KINDS.items() if c.wired)
