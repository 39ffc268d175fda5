"""Dataclass fields that carry their help text and their bounds, and the check of a value against them.

A config is a frozen dataclass whose every field is an ``option``: its metadata holds what the
command line shows (``--help``, the flag's name) and what construction checks (``check_fields``), so
a setting is typed, documented and validated in one place.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from collections.abc import Callable
from typing import Any


def listing(names: tuple[str, ...]) -> str:
    """'a, b and c'."""
    return " and ".join(filter(None, (", ".join(names[:-1]), names[-1])))


def option(
    default: Any,
    help: str,
    *,
    low: float | None = None,
    low_open: bool = False,
    high: float | None = None,
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] | None = None,
    flag: str | None = None,
    kind: type | None = None,
) -> Any:
    """A dataclass field with its help text and bounds: ``low`` (inclusive, or exclusive with
    ``low_open``), ``high`` (inclusive), ``choices`` (or a function that names them, read at every
    check: the cell kinds, which ``cells.registry.register`` adds to); ``flag`` when the flag is not the field's name;
    ``kind`` when the default (None: the policy's default) does not show the type."""
    meta = {
        "help": help,
        "low": low,
        "low_open": low_open,
        "high": high,
        "choices": choices,
        "flag": flag,
        "kind": kind or type(default),
    }
    if isinstance(default, (dict, list)):  # a mutable default: each config gets its own copy
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def flag_name(field: dataclasses.Field) -> str:
    return "--" + (field.metadata.get("flag") or field.name.replace("_", "-"))


def check_fields(obj: Any) -> None:
    """Types and bounds of every field of a config dataclass, from its metadata."""
    for f in dataclasses.fields(obj):
        value, meta, name = getattr(obj, f.name), f.metadata, flag_name(f)
        if value is None and f.default is None:  # left to the cell (OdeOptions.unfolds)
            continue
        kind = meta.get("kind", type(f.default))
        if kind in (dict, list):
            if kind is list and not isinstance(value, list):
                raise ValueError(f"{name} must be a JSON list, got {value!r}")
            if kind is dict and (not isinstance(value, dict) or not all(isinstance(k, str) for k in value)):
                raise ValueError(f"{name} must be a JSON object with string keys, got {value!r}")
            try:
                json.dumps(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must hold JSON values only, got {value!r}") from None
            continue
        if kind is bool:
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be true or false, got {value!r}")
            continue
        if kind in (int, float):
            integral = kind is int
            if isinstance(value, bool) or not isinstance(value, numbers.Integral if integral else numbers.Real):
                raise ValueError(f"{name} must be {'a whole number' if integral else 'a number'}, got {value!r}")
            value = kind(value)
            object.__setattr__(obj, f.name, value)  # numpy scalars -> plain, JSON-able numbers
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            low, high = meta.get("low"), meta.get("high")
            if low is not None and (value <= low if meta.get("low_open") else value < low):
                raise ValueError(f"{name} must be {'>' if meta.get('low_open') else '>='} {low:g}, got {value:g}")
            if high is not None and value > high:
                raise ValueError(f"{name} must be <= {high:g}, got {value:g}")
        choices = choices_of(f)
        if choices and value not in choices:
            raise ValueError(f"{name} {value!r} is unknown; choose from {', '.join(choices)}")


def choices_of(field: dataclasses.Field) -> tuple[str, ...] | None:
    """The values a field's metadata allows, None where any (within its bounds) are."""
    choices = field.metadata.get("choices")
    return choices() if callable(choices) else choices
