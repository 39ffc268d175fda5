"""``--env-wrappers``: gymnasium wrappers named by the user, put around the env in order after ``gym.make``.

The flag holds a JSON list whose items are ``"module:Class"`` or ``{"module:Class": {kwargs}}``, as
RL Zoo's ``env_wrapper`` takes them; each is called as ``Class(env, **kwargs)``. They are part of
what the run trains on: ``config.json`` records them and every maker of the env (the trainer, the
env subprocesses, evaluation, the export, the launcher and the search) applies them through
``EnvSpec``. A wrapper that cannot be imported or built is one line naming it and why.
"""

from __future__ import annotations

import importlib
import json
from typing import Any

FORM = '"module:Class" or {"module:Class": {kwargs}}'
Wrappers = tuple[tuple[str, dict[str, Any]], ...]  # (module:Class, kwargs) in the order they wrap


def _one_line(e: BaseException) -> str:
    return f"{type(e).__name__}: {' '.join(str(e).split())}"


def parse_wrappers(items: Any) -> Wrappers:
    """The flag's JSON value as (name, kwargs) pairs; a ValueError (one line) for any other form."""
    if not isinstance(items, list):
        raise ValueError(f"--env-wrappers must be a JSON list of {FORM}, got {json.dumps(items, default=repr)}")
    pairs = []
    for item in items:
        if isinstance(item, dict) and len(item) == 1:
            ((name, kwargs),) = item.items()
        else:
            name, kwargs = item, {}
        named = isinstance(name, str) and name.count(":") == 1 and all(name.split(":"))
        if not (named and isinstance(kwargs, dict)):
            raise ValueError(f"--env-wrappers item {json.dumps(item, default=repr)} is not {FORM}")
        pairs.append((name, dict(kwargs)))
    return tuple(pairs)


def wrapper_class(name: str) -> Any:
    """``module:Class`` imported; a ValueError (one line) naming it where it cannot be."""
    module, attr = name.split(":")
    try:
        found = getattr(importlib.import_module(module), attr)
    except AttributeError:
        raise ValueError(f"--env-wrappers {name!r}: module {module!r} has no {attr!r}") from None
    except Exception as e:  # the user's module failed to import: ImportError or its own error
        raise ValueError(f"--env-wrappers {name!r} cannot be imported ({_one_line(e)})") from None
    if not callable(found):
        raise ValueError(f"--env-wrappers {name!r} is a {type(found).__name__}, not a wrapper class")
    return found


def check_wrappers(items: Any) -> None:
    """Each wrapper of the flag's value in its form and importable (a ValueError, one line, if not)."""
    for name, _ in parse_wrappers(items):
        wrapper_class(name)


def apply_wrappers(env: Any, wrappers: Wrappers, env_id: str) -> Any:
    """``env`` wrapped in each of ``wrappers``, the first innermost."""
    import gymnasium as gym

    for name, kwargs in wrappers:
        cls = wrapper_class(name)
        try:
            env = cls(env, **kwargs)
        except Exception as e:  # the wrapper refused the env or its kwargs, in its own words
            raise ValueError(f"--env-wrappers {name!r} cannot wrap {env_id!r} ({_one_line(e)})") from None
        if not isinstance(env, gym.Env):
            raise ValueError(f"--env-wrappers {name!r} made a {type(env).__name__}, not a gymnasium env")
    return env
