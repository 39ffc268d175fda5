"""One-file checkpoints, written atomically: a kill during a save leaves the previous one intact.

A checkpoint holds the policy's weights, the optimizer's state, the observation and
reward normalisation statistics, the step counters and every RNG's state, so a
resumed run continues where it stopped and an evaluation runs the trained policy.
"""

from __future__ import annotations

import json
import os
import zipfile
from typing import TYPE_CHECKING

import numpy as np

from derl_rnn.config import TrainConfig, from_dict
from derl_rnn.files import replace_atomically

if TYPE_CHECKING:  # imported inside load_policy: reading a checkpoint's info needs no TensorFlow
    from derl_rnn.envs import ObsNormalizer
    from derl_rnn.policy import ActorCritic

CHECKPOINT = "checkpoint.npz"
CONFIG = "config.json"


def save(run_dir: str, policy, optimizer, info: dict, arrays: dict[str, dict]) -> None:
    """``info`` is JSON (counters, numpy RNG state); ``arrays`` maps a group name to arrays."""
    # by position: Keras variable paths carry per-process counters (lstm_cell_2), build order does not
    data = {f"policy/{i}": v.numpy() for i, v in enumerate(policy.weights)}
    data.update({f"optimizer/{i}": v.numpy() for i, v in enumerate(optimizer.variables)})
    data.update({f"{group}/{k}": np.asarray(v) for group, d in arrays.items() for k, v in d.items()})
    data["info"] = np.array(json.dumps(info))
    with replace_atomically(os.path.join(run_dir, CHECKPOINT), "wb") as f:
        np.savez(f, **data)


def _read(run_dir: str) -> dict[str, np.ndarray]:
    """Every array of the checkpoint; a truncated or foreign file is a ValueError naming it."""
    path = os.path.join(run_dir, CHECKPOINT)
    try:
        with np.load(path) as f:
            data = {k: f[k] for k in f.files}
        json.loads(str(data["info"]))
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path} is corrupt or not a derl_rnn checkpoint ({type(e).__name__}: {e})") from None
    return data


def _assign(variables: list, data: dict[str, np.ndarray], prefix: str, path: str) -> None:
    """Check every array before assigning any, so a mismatched checkpoint changes nothing."""
    stored = sum(k.startswith(prefix + "/") for k in data)
    if stored != len(variables):
        raise ValueError(f"{path} holds {stored} {prefix} arrays, this {prefix} has {len(variables)} variables")
    for i, v in enumerate(variables):
        if data[f"{prefix}/{i}"].shape != tuple(v.shape):
            raise ValueError(
                f"{path}: {prefix} array {i} has shape {data[f'{prefix}/{i}'].shape}, its variable {tuple(v.shape)}"
            )
    for i, v in enumerate(variables):
        v.assign(data[f"{prefix}/{i}"])


def load(run_dir: str, policy, optimizer=None) -> tuple[dict, dict[str, dict]]:
    """Restore weights (and optimizer state) in place; return (info, arrays by group)."""
    data, path = _read(run_dir), os.path.join(run_dir, CHECKPOINT)
    _assign(policy.weights, data, "policy", path)
    if optimizer is not None:
        _assign(optimizer.variables, data, "optimizer", path)
    groups: dict[str, dict] = {}
    for key, value in data.items():
        if "/" in key and not key.startswith(("policy/", "optimizer/")):
            group, name = key.split("/", 1)
            groups.setdefault(group, {})[name] = value
    return json.loads(str(data["info"])), groups


def read_info(run_dir: str) -> dict:
    """The last checkpoint's counters (step, update, ...), without building a policy."""
    return json.loads(str(_read(run_dir)["info"]))


def is_run(run_dir: str) -> bool:
    """A folder with a config and a checkpoint: one that can be resumed or evaluated."""
    return all(os.path.isfile(os.path.join(run_dir, f)) for f in (CONFIG, CHECKPOINT))


def is_started(run_dir: str) -> bool:
    """A folder with a config: a run, or one stopped before its first checkpoint."""
    return os.path.isfile(os.path.join(run_dir, CONFIG))


def read_config(run_dir: str) -> TrainConfig:
    """The run's config; a ``config.json`` of an earlier version gets the new fields' defaults."""
    path = os.path.join(run_dir, CONFIG)
    try:
        with open(path) as f:
            values = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path} cannot be read as JSON ({type(e).__name__}: {e})") from None
    if not isinstance(values, dict):
        raise ValueError(f"{path} holds a {type(values).__name__}, not a config")
    return from_dict(values, source=path)


def load_policy(run_dir: str) -> tuple[ActorCritic, ObsNormalizer, TrainConfig]:
    """A saved policy with its normalisation, for evaluation without the trainer:
    returns (policy, obs_normalizer, config)."""
    from derl_rnn.envs import ObsNormalizer, make_env
    from derl_rnn.policy import build_policy

    if not is_run(run_dir):
        raise ValueError(f"{run_dir!r} is not a run folder (it needs {CONFIG} and {CHECKPOINT})")
    cfg = read_config(run_dir)
    env = make_env(cfg.env)
    policy = build_policy(cfg, env.observation_space, env.action_space)
    env.close()
    _, groups = load(run_dir, policy)
    obs_norm = ObsNormalizer((policy.obs_dim,), enabled=cfg.norm_obs)
    obs_norm.load(groups["obs_norm"])
    return policy, obs_norm, cfg
