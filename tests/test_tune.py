"""python -m derl_rnn.tune: trials train through the launcher and land in a journal that a second
invocation continues; the pruner's verdict, taken from progress.csv, stops a run. Skipped without Optuna."""

import csv
import json
import os
import sys
import threading
import time

import pytest

from derl_rnn.config import PPOConfig
from derl_rnn.studies import runs
from derl_rnn.studies import search as tune
from tests.helpers import requires_extra

optuna = requires_extra("tune", "optuna")
FIXED = ["--", "--num-envs", "2", "--steps-per-env", "64", "--epochs", "1", "--minibatches", "2", "--jit", "false"]


@pytest.mark.slow
def test_search_runs_trials_and_a_second_invocation_continues_the_study(tmp_path, capsys):
    space = tmp_path / "space.json"
    space.write_text(json.dumps({"lr": {"low": 1e-4, "high": 3e-3, "log": True}, "units": {"choices": [8, 16]}}))
    root = tmp_path / "runs"
    flags = ["--space", str(space), "--root", str(root), "--seed", "0"]
    assert tune.main([*flags, "--trials", "1", *FIXED, "--total-steps", "256"]) == 0
    journal = root / "study.journal"
    assert journal.stat().st_size > 0
    capsys.readouterr()
    assert tune.main([*flags, "--trials", "2", *FIXED, "--total-steps", "256"]) == 0
    out = capsys.readouterr().out  # the study went on with one new trial
    assert "trial-0001: trained, exit 0" in out and "trial-0000:" not in out
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(journal)))
    trials = optuna.load_study(study_name="derl_rnn", storage=storage).trials
    assert [t.state for t in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    assert all(t.params["units"] in (8, 16) and 1e-4 <= t.params["lr"] <= 3e-3 for t in trials)
    assert all(len(t.intermediate_values) == tune.REPORTS for t in trials)  # every tenth of 256 steps reported
    with open(root / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted(int(r["trial"]) for r in rows) == [0, 1] and (root / "importance.png").stat().st_size > 0
    for t in trials:
        assert json.load(open(root / f"trial-{t.number:04d}" / "config.json"))["units"] == t.params["units"]


def test_trials_csv_keeps_a_pruned_trials_last_report_apart_from_the_objective(tmp_path):
    study = optuna.create_study(direction="minimize")
    pruned = study.ask({"lr": optuna.distributions.FloatDistribution(1e-4, 1e-2)})
    pruned.report(480.0, 2)  # Optuna stores this running mean as the pruned trial's value
    study.tell(pruned, state=optuna.trial.TrialState.PRUNED)
    complete = study.ask({"lr": optuna.distributions.FloatDistribution(1e-4, 1e-2)})
    complete.report(120.0, 10)
    study.tell(complete, 90.0)
    tune.write_results(study, str(tmp_path), {"lr": {"low": 1e-4, "high": 1e-2}})
    with open(tmp_path / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["trial"], r["state"], r["value"]) for r in rows] == [("1", "complete", "90.0"), ("0", "pruned", "")]
    assert [r["last report (tenth: running mean)"] for r in rows] == ["10: 120.00", "2: 480.00"]


def test_bad_space_is_one_line_exit_2(tmp_path, capsys):
    for text, named in [("{", "--space"), ('{"lr": {"low": 1}}', "'lr'"), ('{"colour": {"choices": [1]}}', "colour")]:
        (tmp_path / "space.json").write_text(text)
        with pytest.raises(SystemExit) as stop:
            tune.main(["--space", str(tmp_path / "space.json"), "--root", str(tmp_path)])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and named in err


class AlwaysPrune(optuna.pruners.BasePruner):
    def prune(self, study, trial):
        return True


def test_a_pruned_trial_gets_a_stop_request_and_its_run_stops(tmp_path, monkeypatch):
    root = str(tmp_path)
    trial = optuna.create_study(pruner=AlwaysPrune()).ask()
    os.makedirs(tmp_path / "trial-0000")
    (tmp_path / "trial-0000" / "progress.csv").write_text("step,episode_length\n100,20\n200,30\n")
    watch = tune.Watch(root, "episode_length", {"trial-0000": (trial, 1000)})
    watch.poll()
    assert trial.storage.get_trial(trial._trial_id).intermediate_values == {1: 20.0}
    assert watch.pruned == {"trial-0000"} and os.path.exists(tmp_path / "trial-0000.stop")
    # the launcher, on whichever backend, interrupts a run so asked (a sleeper stands in for derl_rnn.run);
    # a request left from before is dropped when the run starts
    # the sleeper installs Python's SIGINT handler itself, as derl_rnn.run does: a process started in the
    # background (nohup, CI) inherits SIGINT ignored, and Python then leaves it ignored
    sleeper = "import signal, time; signal.signal(signal.SIGINT, signal.default_int_handler); time.sleep(60)"
    monkeypatch.setattr(runs, "RUN", [sys.executable, "-c", sleeper])
    runs.request_stop(root, "new")
    threading.Timer(1.0, runs.request_stop, (root, "new")).start()
    start = time.time()
    resumed, code = runs.run_to_total(runs.RunSpec("new", PPOConfig(total_steps=1024)), root, {})
    assert not resumed and code != 0 and 1 < time.time() - start < 30


@pytest.mark.slow
def test_a_killed_search_resumes_its_running_trial(tmp_path):
    """SIGKILL to the driver mid-trial: its run stops with a checkpoint (it dies with its launcher),
    and a relaunch trains that same trial on from there instead of leaving it RUNNING."""
    import signal
    import subprocess

    from derl_rnn.run_files import run_folder

    space = tmp_path / "space.json"
    space.write_text(json.dumps({"lr": {"low": 1e-4, "high": 3e-3, "log": True}}))
    root = tmp_path / "runs"
    flags = ["--space", str(space), "--root", str(root), "--seed", "0", "--trials", "1", "--workers", "1"]
    total = 128 * 100
    fixed = [*FIXED, "--total-steps", str(total), "--save-every", "1"]
    driver = subprocess.Popen([sys.executable, "-m", "derl_rnn.tune", *flags, *fixed], stdout=subprocess.DEVNULL)
    run_dir = root / "trial-0000"
    deadline = time.time() + 180
    while time.time() < deadline and not run_folder.is_run(str(run_dir)):
        time.sleep(0.2)
    os.kill(driver.pid, signal.SIGKILL)
    driver.wait()
    while time.time() < deadline and run_folder.holder(str(run_dir)) is not None:
        time.sleep(0.2)
    stopped_at = run_folder.saved_step(str(run_dir))
    assert 0 < stopped_at < total
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(root / "study.journal")))
    (left,) = optuna.load_study(study_name="derl_rnn", storage=journal).trials
    assert left.state == optuna.trial.TrialState.RUNNING
    out = subprocess.run([sys.executable, "-m", "derl_rnn.tune", *flags, *fixed], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "trial 0: left running by a driver that stopped; resumed" in out.stdout
    assert "trial-0000: resumed, exit 0" in out.stdout
    (done,) = optuna.load_study(study_name="derl_rnn", storage=journal).trials
    assert done.state == optuna.trial.TrialState.COMPLETE and done.params == left.params
    assert run_folder.saved_step(str(run_dir)) == total
