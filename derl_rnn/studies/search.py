"""Hyperparameter search: ``python -m derl_rnn.tune --space SPACE.json [flags] -- [derl_rnn.run flags]``.

Optuna asks for settings (TPE), each trial is one training run through the experiments' launcher
(``--backend local`` or ``ray``, the same skip/resume logic and folder layout: ROOT/trial-NNNN),
and the run's own learning curve (``progress.csv``) is the measure: at each tenth of the budget
the mean of ``--metric`` so far is reported, and a median pruner stops a trial that is behind the
median of the trials before it at that point (the run gets a stop request and exits with its
checkpoint intact). The objective is the mean of ``--metric`` over the last ``--window`` env steps
(0: the whole run, the area under the learning curve, which rewards learning fast).

The study lives in ``--storage``: a journal file (default ROOT/study.journal) or an RDB URL
(``sqlite:///x.db``, ``postgresql://...``), so any number of invocations, on one machine or many
sharing the storage and ROOT, add to the same study; each stops once the study holds ``--trials``
finished trials. The settings after ``--`` are fixed (those of ``derl_rnn.run``); SPACE.json
names what varies, by config field, e.g.

    {"lr": {"low": 1e-4, "high": 3e-3, "log": true}, "epochs": {"low": 2, "high": 10},
     "units": {"choices": [8, 16, 32]}}

(integer bounds sample integers). Writes ROOT/trials.csv, the best trials first, and
ROOT/importance.png (parameter importances). Needs the extra: ``pip install -e ".[tune]"``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import math
import os
import sys
import threading
import time
from typing import Any

import numpy as np

from derl_rnn.cli import Parser, parse_config, positive_int
from derl_rnn.config import TrainConfig, from_dict
from derl_rnn.run_files import run_folder
from derl_rnn.studies.launcher import add_launch_flags, launch, launch_options
from derl_rnn.studies.runs import RunSpec, request_stop
from derl_rnn.system.quiet import import_tensorflow

PROG = "python -m derl_rnn.tune"
REPORTS = 10  # intermediate values per trial, at each tenth of its budget
POLL_S = 2.0  # how often the learning curves are read while trials run


def read_space(path: str, base: TrainConfig) -> dict[str, dict[str, Any]]:
    """The search space of ``path``, checked: every name a setting, every range sampled at its ends
    makes a valid config. ValueError (one line) otherwise."""
    try:
        with open(path) as f:
            space = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"--space {path!r}: {e}") from None
    if not isinstance(space, dict) or not space:
        raise ValueError(f'--space {path!r} must hold an object of settings, e.g. {{"lr": {{"low": 1e-4, ...}}}}')
    for name, spec in space.items():
        ok = isinstance(spec, dict) and (
            (set(spec) == {"choices"} and isinstance(spec["choices"], list) and spec["choices"])
            or (
                set(spec) in ({"low", "high"}, {"low", "high", "log"})
                and all(isinstance(spec[k], (int, float)) and not isinstance(spec[k], bool) for k in ("low", "high"))
                and spec["low"] < spec["high"]
                and isinstance(spec.get("log", False), bool)
            )
        )
        if not ok:
            raise ValueError(
                f'--space: {name!r} needs {{"low": A, "high": B}} (A < B, optional "log") or {{"choices": [...]}}'
            )
        for value in spec["choices"] if "choices" in spec else (spec["low"], spec["high"]):
            trial_config(base, {name: value})
    return space


def trial_config(base: TrainConfig, params: dict[str, Any]) -> TrainConfig:
    """``base`` with ``params`` (field names, the ODE options among them) -> a validated config."""
    return from_dict({**base.to_dict(), **params}, source="--space")


def suggest(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    params = {}
    for name, spec in space.items():
        if "choices" in spec:
            params[name] = trial.suggest_categorical(name, spec["choices"])
        elif isinstance(spec["low"], int) and isinstance(spec["high"], int):
            params[name] = trial.suggest_int(name, spec["low"], spec["high"], log=spec.get("log", False))
        else:
            params[name] = trial.suggest_float(name, spec["low"], spec["high"], log=spec.get("log", False))
    return params


def curve(run_dir: str, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """The run's (steps, metric) so far; empty before its first row."""
    from derl_rnn.analysis.curves import read_curve

    if not os.path.isfile(os.path.join(run_dir, "progress.csv")):
        return np.zeros(0), np.zeros(0)
    return read_curve(run_dir, metric)


def objective(steps: np.ndarray, values: np.ndarray, total: int, window: int) -> float:
    """The mean of the metric over the last ``window`` steps of ``total`` (0: all of them); NaN without any."""
    kept = values[steps > total - window] if window else values
    return float(kept.mean()) if len(kept) else math.nan


class Watch:
    """Reports the learning curves of a batch of running trials to Optuna and stops the ones the
    pruner gives up on."""

    def __init__(self, root: str, metric: str, trials: dict[str, tuple[Any, int]]):
        self.root, self.metric, self.trials = root, metric, trials  # name -> (trial, total steps)
        self.reported = dict.fromkeys(trials, 0)
        self.pruned: set[str] = set()

    def poll(self) -> None:
        for name, (trial, total) in self.trials.items():
            if name in self.pruned:
                continue
            steps, values = curve(os.path.join(self.root, name), self.metric)
            while self.reported[name] < REPORTS and len(steps):
                k = self.reported[name] + 1
                point = total * k / REPORTS
                if steps[-1] < point:
                    break
                trial.report(float(values[: max(1, np.searchsorted(steps, point, "right"))].mean()), k)
                self.reported[name] = k
                if trial.should_prune():
                    request_stop(self.root, name)
                    self.pruned.add(name)
                    break


def orphans(study: Any, base: TrainConfig, root: str, size: int) -> dict[str, tuple[Any, TrainConfig]]:
    """Up to ``size`` RUNNING trials that no process trains, because their driver was killed: run
    folder name -> (the trial, to report to and tell, its config). Such a trial's run folder exists
    and is free (its run stopped with a checkpoint, or was killed: the lock died with it); a trial
    whose run has not made its folder yet is some live driver's."""
    import optuna

    found = {}
    for frozen in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        name = f"trial-{frozen.number:04d}"
        run_dir = os.path.join(root, name)
        if not os.path.isdir(run_dir) or run_folder.holder(run_dir) is not None:
            continue
        # Optuna's own way to a live Trial of a stored one (no public constructor takes a number)
        found[name] = (optuna.trial.Trial(study, frozen._trial_id), trial_config(base, frozen.params))
        print(f"trial {frozen.number}: left running by a driver that stopped; resumed", flush=True)
        if len(found) == size:
            break
    return found


def run_batch(study: Any, args: argparse.Namespace, base: TrainConfig, space: dict, root: str, size: int) -> None:
    """Take up to ``size`` trials (those a killed driver left first, then new ones), train them together
    through the launcher while watching their curves, tell the results."""
    import optuna

    asked = orphans(study, base, root, size)
    for _ in range(size - len(asked)):
        trial = study.ask()
        try:
            config = trial_config(base, suggest(trial, space))
        except ValueError as e:  # a combination the config refuses, e.g. --total-steps vs --num-envs
            print(f"trial {trial.number}: {e}; failed", flush=True)
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            continue
        asked[f"trial-{trial.number:04d}"] = (trial, config)
    specs = [RunSpec(name, config) for name, (_, config) in asked.items()]
    watch = Watch(root, args.metric, {name: (trial, config.total_steps) for name, (trial, config) in asked.items()})
    stored = study.get_trials(deepcopy=False)
    for name, (trial, _) in asked.items():  # a resumed trial has reported its first tenths already
        watch.reported[name] = len(stored[trial.number].intermediate_values)
    statuses: dict[str, int] = {}
    trainer = threading.Thread(target=lambda: statuses.update(launch(specs, root, **launch_options(args))), daemon=True)
    trainer.start()
    try:
        while trainer.is_alive():
            watch.poll()
            trainer.join(POLL_S)
        watch.poll()
    except ValueError:  # progress.csv has no column --metric: stop the batch, then say so
        for name in asked:
            request_stop(root, name)
        trainer.join()
        raise
    for name, (trial, config) in asked.items():
        value = math.nan
        if statuses.get(name) == 0:
            value = objective(*curve(os.path.join(root, name), args.metric), config.total_steps, args.window)
        if name in watch.pruned:
            study.tell(trial, state=optuna.trial.TrialState.PRUNED)
            how = "pruned"
        elif math.isnan(value):
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            how = f"failed (exit {statuses.get(name)})"
        else:
            study.tell(trial, value)
            how = f"{args.metric} {value:.1f}"
        print(f"trial {trial.number}: {how}; {trial.params}", flush=True)


def write_results(study: Any, root: str, space: dict) -> None:
    """ROOT/trials.csv (finished trials, best first) and ROOT/importance.png."""
    import optuna

    from derl_rnn.studies.experiment import write_table

    done = [t for t in study.trials if t.state.is_finished()]
    complete = [t for t in done if t.state == optuna.trial.TrialState.COMPLETE]
    sign = 1 if study.direction == optuna.study.StudyDirection.MINIMIZE else -1
    complete.sort(key=lambda t: sign * t.value)
    # a pruned trial's value in Optuna is its last report, the running mean at that tenth of its budget:
    # not the objective, so it goes in a column of its own
    rows = [
        (
            t.number,
            t.state.name.lower(),
            round(t.value, 2) if t in complete else None,
            _last_report(t),
            *(t.params.get(n) for n in space),
        )
        for t in complete + [t for t in done if t not in complete]
    ]
    header = ("trial", "state", "value", "last report (tenth: running mean)", *space)
    write_table(os.path.join(root, "trials.csv"), header, rows)
    if len(complete) >= 2 and len(space) >= 2:
        print(plot_importance(optuna.importance.get_param_importances(study), os.path.join(root, "importance.png")))


def _last_report(trial: Any) -> str | None:
    if not trial.intermediate_values:
        return None
    k = max(trial.intermediate_values)
    return f"{k}: {trial.intermediate_values[k]:.2f}"


def plot_importance(importance: dict[str, float], path: str) -> str:
    from matplotlib.figure import Figure

    from derl_rnn.analysis.figures import save_figure

    fig = Figure(figsize=(6, 0.5 + 0.4 * len(importance)), layout="constrained")
    ax = fig.add_subplot()
    names = list(importance)[::-1]
    ax.barh(names, [importance[n] for n in names])
    ax.set(xlabel="importance (fANOVA, share of the objective's variance)", title="Parameter importance")
    ax.grid(alpha=0.3, axis="x")
    return save_figure(fig, path)


def parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, doc=__doc__)
    p.add_argument("--space", required=True, help="JSON file of the settings to search (see the module's doc)")
    p.add_argument("--study", default="derl_rnn", help="study name within the storage")
    p.add_argument("--storage", default="", help="journal file or RDB URL ('' = ROOT/study.journal)")
    p.add_argument("--root", default="", help="folder of the trials' runs ('' = runs/tune-STUDY)")
    p.add_argument("--trials", type=positive_int, default=20, help="finished trials the study should hold")
    p.add_argument("--metric", default="episode_length", help="column of progress.csv to optimise")
    p.add_argument("--direction", choices=("maximize", "minimize"), default="maximize")
    p.add_argument("--window", type=int, default=0, help="objective: the metric's mean over the last N steps (0: all)")
    p.add_argument("--prune-after", type=int, default=4, help="trials that finish before pruning starts")
    p.add_argument("--seed", type=int, default=None, help="the sampler's seed (None: random)")
    add_launch_flags(p, workers_help="trials at a time, on either backend (a batch: asked, trained, told together)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    own, fixed = (argv[: argv.index("--")], argv[argv.index("--") + 1 :]) if "--" in argv else (argv, [])
    p = parser()
    args = p.parse_args(own)
    if importlib.util.find_spec("optuna") is None:
        p.error('the search needs Optuna: pip install -e ".[tune]"')
    base, _, resume = parse_config(fixed, f"{PROG} ... --")
    if resume:
        p.error("--resume is not a setting to search with")
    try:
        space = read_space(args.space, base)
    except ValueError as e:
        p.error(str(e))
    import_tensorflow()  # the run folders' readers load it: quietly, once
    import optuna

    root = os.path.abspath(args.root or os.path.join("runs", f"tune-{args.study}"))
    os.makedirs(root, exist_ok=True)
    storage = args.storage or os.path.join(root, "study.journal")
    if "://" not in storage:
        storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        storage=storage,
        study_name=args.study,
        direction=args.direction,
        load_if_exists=True,
        sampler=optuna.samplers.TPESampler(seed=args.seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=args.prune_after, n_warmup_steps=REPORTS // 5),
    )
    start = time.time()
    with contextlib.ExitStack() as stack:
        if args.backend == "ray":  # one connection for every batch
            from derl_rnn.studies import ray_backend

            stack.enter_context(ray_backend.cluster(args.address))
        while (finished := sum(t.state.is_finished() for t in study.trials)) < args.trials:
            try:
                run_batch(study, args, base, space, root, min(args.workers, args.trials - finished))
            except ValueError as e:
                p.error(f"--metric {args.metric!r}: {e}")
    print(f"study {args.study!r}: {finished} finished trials ({time.time() - start:.0f} s here)", flush=True)
    write_results(study, root, space)
    return 0


if __name__ == "__main__":
    sys.exit(main())
