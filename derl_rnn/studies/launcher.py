"""The launcher every experiment trains through: runs in parallel processes, restartable.

Each run is ``python -m derl_rnn.run FLAGS --logdir ROOT --run-name NAME`` in its own
process (TensorFlow keeps per-process state, and a crash stays in its run), its flags made
from its config (``cli.to_argv``), with
its output in ``ROOT/NAME.log``. Launching the same sweep again is always safe:

- a finished run (its checkpoint's step has reached the requested total) is skipped;
- an interrupted one (config and checkpoint, short of the total) continues with
  ``--resume``, with ``--total-steps`` when the sweep now asks for more;
- a folder killed before its first checkpoint holds nothing to keep and starts over.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import shutil
import subprocess
import sys
import time

from derl_rnn import checkpoint
from derl_rnn.cli import to_argv
from derl_rnn.compile_cache import with_cache
from derl_rnn.config import TrainConfig

XLA_CACHE = "xla_cache"  # ROOT/xla_cache: XLA's compiled programs, shared by the sweep's runs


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
    if checkpoint.is_run(run_dir):
        if checkpoint.read_info(run_dir)["step"] >= total:  # the checkpoint, not the log, says done
            return None
        more = [] if checkpoint.read_config(run_dir).total_steps >= total else ["--total-steps", str(total)]
        return ["--resume", run_dir, *more]
    if os.path.exists(run_dir):  # killed before its first checkpoint
        shutil.rmtree(run_dir)
    return to_argv(dataclasses.replace(spec.config, logdir=root, run_name=spec.name))


def _run(spec: RunSpec, root: str, args: list[str]) -> int:
    with open(os.path.join(root, spec.name + ".log"), "a") as log:
        log.write(f"$ python -m derl_rnn.run {' '.join(args)}\n")
        log.flush()
        env = with_cache(dict(os.environ), os.path.join(root, XLA_CACHE))  # a sweep's seeds compile once
        cmd = [sys.executable, "-m", "derl_rnn.run", *args]
        return subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env).returncode


def launch(specs: list[RunSpec], root: str, workers: int = 2) -> dict[str, int]:
    """Bring every run of ``specs`` to its total with ``workers`` processes at a time ->
    exit status by run name (0 for runs already finished). Prints one line per run."""
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError("run names in a sweep must be unique")
    os.makedirs(root, exist_ok=True)
    todo, status = {}, {}
    for spec in specs:
        try:
            todo[spec.name] = (spec, plan(spec, root))
        except ValueError as e:  # a corrupt folder: the user decides what to do with it
            print(f"{spec.name}: {e}; left as it is", flush=True)
            status[spec.name] = 2
            continue
        if todo[spec.name][1] is None:
            status[spec.name] = 0
            print(f"{spec.name}: finished, skipped", flush=True)
    start = time.time()
    with concurrent.futures.ThreadPoolExecutor(max(1, workers)) as pool:
        futures = {
            pool.submit(_run, spec, root, args): (name, args[0] == "--resume")
            for name, (spec, args) in todo.items()
            if args is not None
        }
        for done in concurrent.futures.as_completed(futures):
            name, resumed = futures[done]
            status[name] = done.result()
            how = "resumed" if resumed else "trained"
            print(
                f"{name}: {how}, exit {status[name]} ({time.time() - start:.0f} s; log {root}/{name}.log)", flush=True
            )
    return {name: status[name] for name in names}
