"""A cell kind of ``cells.registry`` built: its class imported and called with the options it takes."""

from __future__ import annotations

import importlib
from typing import Any

import keras

from derl_rnn.cells import registry
from derl_rnn.cells.ode import resolve


def imported(path: str) -> Any:
    module, attr = path.split(":")
    return getattr(importlib.import_module(module), attr)


def make_cell(
    kind: str, units: int, name: str | None = None, wiring: dict | None = None, **options: Any
) -> keras.layers.Layer:
    """The Keras cell of ``kind``. ``options`` are an ODE cell's solver, unfolds, grad, rtol, atol and
    dt (``cells.ode.OdeCell``'s arguments), checked for every kind; a dt-only kind takes dt of them,
    the others none. ``name`` (Keras's layer name) makes its variables' paths, which checkpoints key on,
    stable. ``wiring`` (``cells.wiring.make_wiring``'s arguments) wires the kinds that take one."""
    if kind not in registry.KINDS:
        raise ValueError(f"unknown cell {kind!r}; choose from {', '.join(registry.KINDS)}")
    spec, checked = registry.KINDS[kind], resolve(**options)
    args: dict[str, Any] = {"name": name, **spec.args}
    if wiring is not None:
        if not spec.wired:
            raise ValueError(f"a wiring applies to {', '.join(registry.wired_kinds())}, not {kind!r}")
        args["wiring"] = wiring
    if spec.ode:
        args.update(options)
    elif spec.dt:
        args["dt"] = checked.dt
    return imported(spec.wired if wiring is not None else spec.cls)(units, **args)
