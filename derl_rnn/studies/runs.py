"""One run of a study, brought to its total in a process of its own, restartable.

A run is ``python -m derl_rnn.run FLAGS --logdir ROOT --run-name NAME`` in its own process
(TensorFlow keeps per-process state, and a crash stays in its run), its flags made from its
config (``cli.to_argv``), with its output in ``ROOT/NAME.log``. Each run plans itself just
before it starts, so launching the same study again is always safe:

- a finished run (its checkpoint's step has reached the requested total) is skipped;
- an interrupted one (config and checkpoint, short of the total) continues with
  ``--resume``, with ``--total-steps`` when the study now asks for more;
- a folder killed before its first checkpoint holds nothing to keep and starts over.

A file ``ROOT/NAME.stop`` asks a running run to stop (SIGINT: it exits with its checkpoint
intact); it is how the search prunes a trial wherever it runs, since ROOT is the one place
that every machine of a study shares. ``STOPPING`` asks it of every run of this process at once
(the launcher's Ctrl-C). A run has a session of its own, so that a terminal's Ctrl-C reaches the
launcher alone, which passes it on once; a launcher killed outright takes its runs with it
(``stop_signals.die_with_parent``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Mapping

from derl_rnn.cli import to_argv
from derl_rnn.config import TrainConfig
from derl_rnn.run_files import run_folder
from derl_rnn.system.stop_signals import DIE_WITH_PARENT


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run: its folder name under the sweep's root and its config (whose
    ``logdir`` and ``run_name`` the launcher sets)."""

    name: str
    config: TrainConfig


def plan(spec: RunSpec, root: str) -> list[str] | None:
    """The ``derl_rnn.run`` arguments that bring ``spec`` to its total, or None when it is finished."""
    run_dir = os.path.join(root, spec.name)
    total = spec.config.total_steps
    run_folder.check_free(run_dir)  # Busy: a run still trains there (an earlier launcher's orphan, say)
    if run_folder.is_run(run_dir):
        if run_folder.saved_step(run_dir) >= total:
            return None
        saved = run_folder.read_config(run_dir)
        # a study's budget, raised or lowered, is the run's total now
        more = [] if saved.total_steps == total else ["--total-steps", str(total)]
        for name in ("threads", "cores"):  # where it computes now
            if getattr(saved, name) != getattr(spec.config, name):
                more += [f"--{name}", str(getattr(spec.config, name))]
        return ["--resume", run_dir, *more]
    if os.path.exists(run_dir):  # killed before its first checkpoint
        shutil.rmtree(run_dir)
    return to_argv(dataclasses.replace(spec.config, logdir=root, run_name=spec.name))


STOP_SUFFIX = ".stop"
RUN = [sys.executable, "-m", "derl_rnn.run"]
STOPPING = threading.Event()  # set: every run of this process stops with its checkpoint, and none starts
INTERRUPTED = 130  # the exit status of a run stopped by Ctrl-C (128 + SIGINT)


def with_cpus(spec: RunSpec, cpus: int | None, cores: list[int] | None = None) -> RunSpec:
    """``spec`` with ``cpus`` TensorFlow threads (None: its own ``--threads``) and, unless it names
    its own, on ``cores``."""
    cfg = spec.config if cpus is None else dataclasses.replace(spec.config, threads=cpus)
    if cores and not cfg.cores:
        cfg = dataclasses.replace(cfg, cores=",".join(map(str, cores)))
    return dataclasses.replace(spec, config=cfg)


def request_stop(root: str, name: str) -> None:
    """Ask run ``name`` of the sweep in ``root`` to stop, wherever it runs (it checks every second)."""
    with open(os.path.join(root, name + STOP_SUFFIX), "w"):
        pass


def run_to_total(spec: RunSpec, root: str, env: Mapping[str, str], where: str = "") -> tuple[bool, int]:
    """Bring ``spec`` to its total now -> (whether it resumed, exit status; 0 when already finished).
    ``env`` is added to the run's environment; ``where`` (the machine) goes into its log. The run
    stops with a checkpoint if this process dies first (``stop_signals.die_with_parent``)."""
    try:
        args = plan(spec, root)
    except run_folder.Busy as e:  # taken since the launcher looked
        with open(os.path.join(root, spec.name + ".log"), "a") as log:
            log.write(f"not started: {e}\n")
        return False, 2
    if args is None:
        return False, 0
    if STOPPING.is_set():  # the launcher is stopping: no new run
        return False, INTERRUPTED
    stop = os.path.join(root, spec.name + STOP_SUFFIX)
    with contextlib.suppress(FileNotFoundError):  # an old request: this launch wants the run
        os.remove(stop)
    with open(os.path.join(root, spec.name + ".log"), "a") as log:
        log.write(f"$ python -m derl_rnn.run {' '.join(args)}{f'  # on {where}' if where else ''}\n")
        log.flush()
        run_env = {**os.environ, **env, DIE_WITH_PARENT: str(os.getpid())}
        run = subprocess.Popen([*RUN, *args], stdout=log, stderr=subprocess.STDOUT, env=run_env, start_new_session=True)
        told = False
        while True:
            try:
                return args[0] == "--resume", run.wait(timeout=1)
            except subprocess.TimeoutExpired:
                if os.path.exists(stop) or (STOPPING.is_set() and not told):
                    run.send_signal(signal.SIGINT)
                    told = True
                    with contextlib.suppress(FileNotFoundError):
                        os.remove(stop)
