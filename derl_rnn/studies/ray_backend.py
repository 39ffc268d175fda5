"""The launcher's Ray backend: each run is one Ray Tune trial, placed anywhere on a cluster.

A trial is ``runs.run_to_total`` (plan, then ``python -m derl_rnn.run`` in a subprocess),
run on whichever node has ``cpus`` CPUs free, so a finished run is skipped, an interrupted one
resumes and an empty one restarts exactly as they do locally. The runs read and write ROOT
itself, so on a cluster ROOT must be one folder that every node mounts at the same path (NFS or
the like); Tune's own records (since Ray 2.7 they go to ``storage_path``, not to each node) go
to ROOT/ray, on that same storage. A trial whose node dies is tried again (up to twice), and
then it plans again: it resumes from the checkpoint its run left in ROOT.

Needs the optional extra: ``pip install -e ".[ray]"`` on every node.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import ray
from ray import tune

from derl_rnn.studies.runs import RunSpec, run_to_total


def _trial(config: dict[str, Any], specs: Mapping[str, RunSpec], root: str, env: Mapping[str, str]) -> None:
    node = ray.get_runtime_context().get_node_id()
    start = time.time()
    resumed, code = run_to_total(specs[config["name"]], root, env, where=f"Ray node {node}")
    tune.report({"exit_status": code, "resumed": resumed, "node": node, "seconds": time.time() - start})


class _Report(tune.Callback):
    """Hands each run's result to the launcher as its trial ends, so lines print as runs finish."""

    def __init__(self, report: Callable[[str, bool, int, float | None], None]):
        self.report = report

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict, **info: Any) -> None:
        self.report(trial.config["name"], result["resumed"], result["exit_status"], result["seconds"])


@contextlib.contextmanager
def cluster(address: str) -> Iterator[None]:
    """Connected to the cluster at ``address`` for the block ('' = the one ``ray start`` left here, else a
    new local one, shut down after it); a connection already open is kept as it is."""
    started = not ray.is_initialized()
    if started:
        ray.init(address=address or None, log_to_driver=False)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def launch(
    specs: list[RunSpec],
    root: str,
    address: str,
    cpus: int,
    env: Mapping[str, str],
    report: Callable[[str, bool, int, float | None], None],
) -> None:
    """Run ``specs`` as trials of ``cpus`` CPUs on the cluster at ``address`` ('' = the one ``ray
    start`` left here, else a new local one); ``report(name, resumed, exit status, seconds)`` per run."""
    with cluster(address):
        trainable = tune.with_parameters(_trial, specs={s.name: s for s in specs}, root=root, env=dict(env))
        tuner = tune.Tuner(
            tune.with_resources(trainable, {"cpu": cpus}),
            param_space={"name": tune.grid_search([s.name for s in specs])},
            run_config=tune.RunConfig(
                name=time.strftime("launch-%Y%m%d-%H%M%S"),
                storage_path=os.path.join(root, "ray"),
                verbose=0,
                callbacks=[_Report(report)],
                failure_config=tune.FailureConfig(max_failures=2),
            ),
        )
        for result in tuner.fit():
            if result.error is not None:  # the trial itself failed every try, not its run
                print(f"{result.config['name']}: Ray trial failed: {result.error}", flush=True)
                report(result.config["name"], False, 1, None)
