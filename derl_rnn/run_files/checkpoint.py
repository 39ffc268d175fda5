"""The checkpoint file, an npz written atomically: a kill during a save leaves the previous one
intact. Where a run keeps its checkpoints is ``derl_rnn.run_files.run_folder``'s.

A checkpoint holds the policy's weights, the optimizer's state, the observation and
reward normalisation statistics, the step counters and every RNG's state, so a
resumed run continues where it stopped and an evaluation runs the trained policy.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np

from derl_rnn.system.files import replace_atomically

FORMAT = 2  # the arrays keyed by variable path; a file without a "format" entry is format 1


def named(variables: list, what: str) -> dict[str, object]:
    """Variables by their Keras path. The policy names every layer (no per-process counters such as
    lstm_cell_2), so a path names the same weight whatever order the layers are built in."""
    by_path = {v.path: v for v in variables}
    if len(by_path) != len(variables):
        paths = [v.path for v in variables]
        raise ValueError(f"two {what} variables share the path {next(p for p in paths if paths.count(p) > 1)!r}")
    return by_path


def save(path: str, policy, optimizer, info: dict, arrays: dict[str, dict]) -> None:
    """``info`` is JSON (counters, numpy RNG state); ``arrays`` maps a group name to arrays."""
    data = {f"policy/{k}": v.numpy() for k, v in named(policy.weights, "policy").items()}
    data.update({f"optimizer/{k}": v.numpy() for k, v in named(optimizer.variables, "optimizer").items()})
    data.update({f"{group}/{k}": np.asarray(v) for group, d in arrays.items() for k, v in d.items()})
    data["info"] = np.array(json.dumps(info))
    data["format"] = np.array(FORMAT)
    with replace_atomically(path, "wb") as f:
        np.savez(f, **data)


def _read(path: str) -> dict[str, np.ndarray]:
    """Every array of the checkpoint; a truncated or foreign file, or one of another format, is a
    ValueError naming it."""
    try:
        with np.load(path) as f:
            data = {k: f[k] for k in f.files}
        json.loads(str(data["info"]))
        held = int(data.get("format", 1))
    except (OSError, EOFError, ValueError, TypeError, KeyError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path} is corrupt or not a derl_rnn checkpoint ({type(e).__name__}: {e})") from None
    if held != FORMAT:
        raise ValueError(
            f"{path} is checkpoint format {held}; this derl_rnn reads format {FORMAT} only "
            "(train the run again, or use the derl_rnn that wrote it)"
        )
    return data


def _assign(variables: list, data: dict[str, np.ndarray], prefix: str, path: str) -> None:
    """Check every array before assigning any, so a mismatched checkpoint changes nothing."""
    stored = {k[len(prefix) + 1 :]: v for k, v in data.items() if k.startswith(prefix + "/")}
    by_key = named(variables, prefix)
    missing, extra = sorted(set(by_key) - set(stored)), sorted(set(stored) - set(by_key))
    if missing or extra:
        which = f"no {prefix} array {missing[0]!r}" if missing else f"a {prefix} array {extra[0]!r} this run lacks"
        raise ValueError(f"{path} does not fit this {prefix}: it holds {which}")
    for key, v in by_key.items():
        if stored[key].shape != tuple(v.shape):
            raise ValueError(
                f"{path}: {prefix} array {key!r} has shape {stored[key].shape}, its variable {tuple(v.shape)}"
            )
    for key, v in by_key.items():
        v.assign(stored[key])


def _check_observation(policy, data: dict[str, np.ndarray], path: str) -> None:
    """A checkpoint of a policy that observed other shapes than this env's is refused naming the
    observation (its normaliser's statistics have the shape), not the first weight that misfits."""
    parts = policy.parts if isinstance(policy.parts, dict) else {"": policy.parts}
    for key, part in parts.items():
        saved = data.get(f"obs_norm/{key}.mean" if key else "obs_norm/mean")
        if saved is not None and saved.shape != part.shape:
            which = f"observation part {key!r}" if key else "observation"
            raise ValueError(
                f"{path} was trained on an {which} of shape {saved.shape}, and the env now gives {part.shape}: "
                "the env changed since; use the env it was trained on, or start a new run"
            )


def load(path: str, policy, optimizer=None) -> tuple[dict, dict[str, dict]]:
    """Restore weights (and optimizer state) in place from the checkpoint at ``path``; return
    (info, arrays by group)."""
    data = _read(path)
    _check_observation(policy, data, path)
    _assign(policy.weights, data, "policy", path)
    if optimizer is not None:
        _assign(optimizer.variables, data, "optimizer", path)
    groups: dict[str, dict] = {}
    for key, value in data.items():
        if "/" in key and not key.startswith(("policy/", "optimizer/")):
            group, name = key.split("/", 1)
            groups.setdefault(group, {})[name] = value
    return json.loads(str(data["info"])), groups


def read_info(path: str) -> dict:
    """The checkpoint's counters (step, update, ...), without building a policy."""
    return json.loads(str(_read(path)["info"]))
