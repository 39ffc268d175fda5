"""The launcher every experiment trains through: a study's runs (``runs``) in parallel.

The runs go to a local pool of ``workers`` processes or, with ``backend="ray"``, one Ray Tune
trial each on a cluster (``ray_backend``); either way each run is ``runs.run_to_total``, so
the skip / resume / restart promises and the folder layout are the same on both.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import importlib.util
import os
import queue
import re
import signal
import time
from collections.abc import Callable, Mapping
from typing import Any

from derl_rnn.cli import Parser, positive_int
from derl_rnn.run_files import run_folder
from derl_rnn.studies.runs import STOPPING, RunSpec, plan, run_to_total, with_cpus
from derl_rnn.system.compile_cache import with_cache
from derl_rnn.system.cpu import CAN_PIN, usable_cores

BACKENDS = ("local", "ray")
XLA_CACHE = "xla_cache"  # ROOT/xla_cache: XLA's compiled programs, shared by the sweep's runs


def launch(
    specs: list[RunSpec],
    root: str,
    workers: int = 2,
    backend: str = "local",
    address: str = "",
    cpus_per_trial: int | None = None,
    env: Mapping[str, str] | None = None,
) -> dict[str, int]:
    """Bring every run of ``specs`` to its total -> exit status by run name (0 for runs already
    finished). Prints one line per run. ``backend`` "local": ``workers`` processes at a time,
    each on cores of its own where together they fill the machine (``--cores``); "ray": one
    trial of ``cpus_per_trial`` CPUs (default 1) per run on the Ray cluster at ``address`` ('' =
    the one ``ray start`` left on this machine, else a new local one; "auto"; host:port),
    ``workers`` unused.
    ``cpus_per_trial`` also sets each run's ``--threads`` (default: the run's own) and the cores
    of a local run; ``env`` adds to each run's environment."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown; choose from {', '.join(BACKENDS)}")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError("run names in a sweep must be unique")
    root = os.path.abspath(root)  # Ray trials run in folders of their own
    os.makedirs(root, exist_ok=True)
    todo, status = [], {}
    for spec in specs:
        try:
            args = plan(spec, root)
        except (ValueError, run_folder.Busy) as e:  # a corrupt or busy folder: the user decides what to do
            anew = f"; remove {os.path.join(root, spec.name)} to train it anew"
            print(f"{spec.name}: {e}; left as it is{'' if isinstance(e, run_folder.Busy) else anew}", flush=True)
            status[spec.name] = 2
            continue
        if args is None:
            status[spec.name] = 0
            print(f"{spec.name}: finished, skipped", flush=True)
        else:
            todo.append(spec)

    def report(name: str, resumed: bool, code: int, seconds: float | None) -> None:
        status[name] = code
        how = "resumed" if resumed else "trained"
        took = "" if seconds is None else f"{seconds:.0f} s; "
        print(f"{name}: {how}, {exit_said(code)} ({took}log {root}/{name}.log)", flush=True)

    cpus = cpus_per_trial or (1 if backend == "ray" else None)
    # XLA's compiled programs in ROOT/xla_cache: a sweep's seeds and resumes compile once
    cache = with_cache({"TF_XLA_FLAGS": os.environ.get("TF_XLA_FLAGS", "")}, os.path.join(root, XLA_CACHE))
    run_env = {**({"OMP_NUM_THREADS": str(cpus)} if cpus else {}), **cache, **(env or {})}
    if todo and backend == "ray":
        from derl_rnn.studies import ray_backend

        ray_backend.launch([with_cpus(s, cpus) for s in todo], root, address, cpus, run_env, report)
    elif todo:
        _local(todo, root, workers, cpus, run_env, report)
    return {name: status[name] for name in names}


def exit_said(code: int) -> str:
    """A run's exit status as the launcher's line gives it: a negative one is the signal that ended
    the process before its own handlers could (a stop during its start-up, before any checkpoint)."""
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"exit {code}"


def _local(
    specs: list[RunSpec],
    root: str,
    workers: int,
    cpus: int | None,
    env: Mapping[str, str],
    report: Callable[[str, bool, int, float | None], None],
) -> None:
    """``workers`` runs at a time. Where they fill the usable cores exactly (``cpus``, or 1, each),
    each takes a block of its own while it trains; with fewer runs than cores the OS places them,
    since another launcher may be using the rest."""
    usable = usable_cores() if CAN_PIN else []
    size = cpus or 1
    blocks: queue.SimpleQueue[list[int] | None] = queue.SimpleQueue()
    for i in range(workers):
        blocks.put(usable[i * size : (i + 1) * size] if workers * size == len(usable) else None)

    def one(spec: RunSpec) -> tuple[bool, int, float]:
        cores = blocks.get()
        start = time.time()  # once its cores are free: the run's own time, not its wait in the queue
        try:
            resumed, code = run_to_total(
                with_cpus(spec, cpus, None if spec.config.vec_env == "async" else cores), root, env
            )
            return resumed, code, time.time() - start
        finally:
            blocks.put(cores)

    pool = concurrent.futures.ThreadPoolExecutor(max(1, workers))
    futures = {pool.submit(one, spec): spec.name for spec in specs}
    pending = set(futures)
    try:
        while pending:  # woken each second: a lock's endless wait would hold Ctrl-C back until a run ends
            finished, pending = concurrent.futures.wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            for done in finished:
                report(futures[done], *done.result())
    except KeyboardInterrupt:
        STOPPING.set()
        print(
            "interrupted: the runs in flight stop with their checkpoints and no other starts; "
            "the same command continues the study",
            flush=True,
        )
        pool.shutdown(wait=True, cancel_futures=True)
        for done in pending:
            if not done.cancelled():
                report(futures[done], *done.result())
        raise
    finally:
        pool.shutdown(wait=True)
        STOPPING.clear()


def backend(text: str) -> str:
    """--backend: checked when parsed, so that a missing Ray stops the script before any run."""
    if text not in BACKENDS:
        raise argparse.ArgumentTypeError(f"{text!r} is unknown; choose from {', '.join(BACKENDS)}")
    if text == "ray" and importlib.util.find_spec("ray") is None:
        raise argparse.ArgumentTypeError('ray needs Ray installed: pip install -e ".[ray]"')
    return text


def ray_address(text: str) -> str:
    if text not in ("", "auto") and not re.fullmatch(r"[^\s:/]+:\d+", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not auto or host:port")
    return text


def add_launch_flags(p: Parser, workers_help: str = "training processes at a time (--backend local)") -> None:
    """Where and how the runs train (the launcher's arguments); ``launch_options`` reads them back."""
    p.add_argument("--workers", type=positive_int, default=2, help=workers_help)
    p.add_argument("--backend", type=backend, default="local", help=f"where the runs train: {', '.join(BACKENDS)}")
    p.add_argument(
        "--address",
        type=ray_address,
        default="",
        help="the Ray cluster: '' = the one `ray start` left on this machine, else a new local one; auto; host:port",
    )
    p.add_argument(
        "--cpus-per-trial",
        type=positive_int,
        default=None,
        metavar="N",
        help="CPUs of one run: its --threads, its block of cores on a local pool, and on Ray its request "
        "(default: the run's own --threads, locally one core each, on Ray 1 CPU)",
    )
    p.checks.append(
        lambda a: (
            f"--address {a.address} needs --backend ray (the local backend has no cluster)"
            if a.address and a.backend != "ray"
            else None
        )
    )


def launch_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of ``launcher.launch`` that the flags of ``add_launch_flags`` give."""
    return dict(workers=args.workers, backend=args.backend, address=args.address, cpus_per_trial=args.cpus_per_trial)
