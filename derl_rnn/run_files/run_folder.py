"""The run folder: its layout, its config, and which folders are runs. Nothing here imports
TensorFlow, so the command line checks a folder before TensorFlow loads.

    RUN_DIR/config.json        the run's TrainConfig (``read_config``, ``write_config``)
    RUN_DIR/spaces.json        the env's observation and action spaces (``read_spaces``, ``write_spaces``)
    RUN_DIR/checkpoint.npz     the latest checkpoint (``derl_rnn.run_files.checkpoint``'s format)
    RUN_DIR/checkpoints/       with --keep-checkpoints: step-N.npz, copies of past checkpoints
    RUN_DIR/progress.csv, tb/  the curves (``derl_rnn.run_files.logger``)
    RUN_DIR/.lock              held by the one process that trains in the folder (``Lock``)

A folder is a *run* once it has a config and a checkpoint (it can be resumed, evaluated,
exported); it is *started* once it has a config (it may have stopped before its first
checkpoint, and then starts over). The spaces let a policy be built without its env, whose
package the process that loads it may not have.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import time
from typing import TYPE_CHECKING

from derl_rnn.config import TrainConfig, from_dict
from derl_rnn.run_files import checkpoint
from derl_rnn.system.files import replace_atomically

if TYPE_CHECKING:  # gymnasium loads where spaces are read or written, not for a check of the folder
    import gymnasium as gym

CONFIG = "config.json"
SPACES = "spaces.json"
CHECKPOINT = "checkpoint.npz"
HISTORY = "checkpoints"
LOCK = ".lock"


class Busy(RuntimeError):
    """Another process trains in the run folder."""


class Lock:
    """The run folder's one writer: an OS file lock on ``RUN_DIR/.lock`` (``flock``), which the
    kernel releases when its process ends, however it ends (SIGKILL too), so a stale lock cannot
    outlive its run. The file holds the writer's PID, for the message the next writer gets.
    Readers (evaluate, export, the analysis) take no lock: they read a training folder freely."""

    def __init__(self, run_dir: str):
        os.makedirs(run_dir, exist_ok=True)
        self.fd = os.open(os.path.join(run_dir, LOCK), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise Busy(_busy(run_dir, holder(run_dir))) from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, str(os.getpid()).encode())

    def release(self) -> None:
        os.close(self.fd)  # closing drops the lock


def _busy(run_dir: str, pid: int | None) -> str:
    return f"{run_dir!r} is in use: process {pid} trains in it; wait for it to end, or stop it first"


def check_free(run_dir: str) -> None:
    """Busy (one line, naming the process) when another process trains in ``run_dir``."""
    pid = holder(run_dir)
    if pid is not None:
        raise Busy(_busy(run_dir, pid))


def holder(run_dir: str) -> int | None:
    """The PID of the process training in ``run_dir``, or None when none is."""
    path = os.path.join(run_dir, LOCK)
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return None
    except BlockingIOError:
        text = os.read(fd, 32).decode(errors="replace").strip()
        return int(text) if text.isdigit() else -1
    finally:
        os.close(fd)


def is_run(run_dir: str) -> bool:
    """A folder with a config and a checkpoint: one that can be resumed or evaluated."""
    return all(os.path.isfile(os.path.join(run_dir, f)) for f in (CONFIG, CHECKPOINT))


def is_started(run_dir: str) -> bool:
    """A folder with a config: a run, or one stopped before its first checkpoint."""
    return os.path.isfile(os.path.join(run_dir, CONFIG))


def require_run(run_dir: str) -> None:
    """A ValueError (one line) unless ``run_dir`` is a run."""
    if not is_run(run_dir):
        raise ValueError(f"{run_dir!r} is not a run folder (it needs {CONFIG} and {CHECKPOINT})")


def read_config(run_dir: str) -> TrainConfig:
    """The run's config; fields its ``config.json`` lacks take their defaults. A file of another
    format than ``config.CONFIG_FORMAT`` is a ValueError naming both."""
    path = os.path.join(run_dir, CONFIG)
    try:
        with open(path) as f:
            values = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path} cannot be read as JSON ({type(e).__name__}: {e})") from None
    if not isinstance(values, dict):
        raise ValueError(f"{path} holds a {type(values).__name__}, not a config")
    return from_dict({"format": 1, **values}, source=path)  # a file without the field is format 1


def write_config(cfg: TrainConfig, run_dir: str) -> None:
    with replace_atomically(os.path.join(run_dir, CONFIG)) as f:
        json.dump(cfg.to_dict(), f, indent=2)


def write_spaces(run_dir: str, observation_space: gym.Space, action_space: gym.Space) -> None:
    """The spaces of the env as ``envs.make_env`` gives it (after the run's wrappers, FlatObs and
    its extras): what ``policy.build_policy`` takes. Infinite bounds are written as JSON's
    ``Infinity``, which Python's json reads."""
    from derl_rnn.data.spaces import space_to_dict

    values = {"observation": space_to_dict(observation_space), "action": space_to_dict(action_space)}
    with replace_atomically(os.path.join(run_dir, SPACES)) as f:
        json.dump(values, f, indent=2)


def read_spaces(run_dir: str) -> tuple[gym.Space, gym.Space]:
    """The (observation, action) spaces ``write_spaces`` wrote when the run started. A folder
    without the file, or a file that cannot be read as spaces, is a ValueError naming it."""
    from derl_rnn.data.spaces import space_from_dict

    path = os.path.join(run_dir, SPACES)
    if not os.path.isfile(path):
        raise ValueError(
            f"{run_dir!r} has no {SPACES} (every start of a run writes it: --resume the run to write it again)"
        )
    try:
        with open(path) as f:
            values = json.load(f)
        return space_from_dict(values["observation"]), space_from_dict(values["action"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AssertionError) as e:
        raise ValueError(f"{path} cannot be read as a run's spaces ({type(e).__name__}: {e})") from None


def new_run_dir(cfg: TrainConfig) -> str:
    """``cfg.logdir/cfg.run_name`` (by default env-alg-policy-sSEED-time); refuses an existing run."""
    name = (
        cfg.run_name
        or f"{cfg.env.replace(':', '_')}-{cfg.alg}-{cfg.policy}-s{cfg.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    run_dir = os.path.join(cfg.logdir, name)
    longest = 255  # NAME_MAX of the common filesystems
    if len(os.fsencode(name)) > longest:
        raise ValueError(f"--run-name is {len(os.fsencode(name))} bytes long; a folder name takes at most {longest}")
    if is_run(run_dir):
        raise ValueError(f"run folder {run_dir!r} already exists; use --resume {run_dir} or another --run-name")
    parent = run_dir
    while not os.path.exists(parent):  # the first folder that exists must be one we can write in
        parent = os.path.dirname(parent) or "."
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        what = "is not a folder" if not os.path.isdir(parent) else "cannot be written"
        raise ValueError(f"--logdir {cfg.logdir!r}: {parent!r} {what}")
    return run_dir


def checkpoint_path(run_dir: str, step: int | None = None) -> str:
    """The latest checkpoint, or the one kept at ``step`` (a ValueError listing those kept, if none)."""
    if step is None:
        return os.path.join(run_dir, CHECKPOINT)
    path = os.path.join(run_dir, HISTORY, f"step-{step}.npz")
    if not os.path.isfile(path):
        kept = ", ".join(map(str, kept_steps(run_dir))) or "none (train with --keep-checkpoints)"
        raise ValueError(f"{run_dir!r} has no checkpoint kept at step {step}; kept: {kept}")
    return path


def saved_step(run_dir: str) -> int:
    """The step of the run's latest checkpoint (the checkpoint, not the log, says how far it got)."""
    return checkpoint.read_info(checkpoint_path(run_dir))["step"]


def kept_steps(run_dir: str) -> list[int]:
    """The steps of the checkpoints kept in ``RUN_DIR/checkpoints``, in order."""
    folder = os.path.join(run_dir, HISTORY)
    names = os.listdir(folder) if os.path.isdir(folder) else []
    return sorted(int(n[5:-4]) for n in names if n.startswith("step-") and n.endswith(".npz") and n[5:-4].isdigit())


def keep_checkpoint(run_dir: str, step: int) -> None:
    """Copy the latest checkpoint to ``checkpoints/step-STEP.npz``."""
    os.makedirs(os.path.join(run_dir, HISTORY), exist_ok=True)
    with (
        open(checkpoint_path(run_dir), "rb") as src,
        replace_atomically(os.path.join(run_dir, HISTORY, f"step-{step}.npz"), "wb") as dst,
    ):
        shutil.copyfileobj(src, dst)
