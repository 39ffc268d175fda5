"""The launcher: finished runs are skipped, interrupted ones resumed, empty ones restarted; and an
experiment's --quick size runs end to end through it."""

import json
import os

import numpy as np
import pytest

from derl_rnn.cli import to_argv
from derl_rnn.config import CONFIG_FORMAT, ReinforceConfig
from derl_rnn.run_files import checkpoint, run_folder
from derl_rnn.studies.launcher import launch
from derl_rnn.studies.runs import RunSpec, plan
from tests.conftest import without_cache_flag


def fake_run(root, name, saved_total, progress_steps, saved_step=None):
    """A run folder as the trainer leaves it (only what the launcher reads); no checkpoint
    when ``saved_step`` is None."""
    run_dir = os.path.join(root, name)
    os.makedirs(run_dir)
    with open(os.path.join(run_dir, "config.json"), "w") as f:
        json.dump({"alg": "reinforce", "format": CONFIG_FORMAT, "total_steps": saved_total}, f)
    if saved_step is not None:
        info, fmt = np.array(json.dumps({"step": saved_step})), np.array(checkpoint.FORMAT)
        np.savez(os.path.join(run_dir, "checkpoint.npz"), info=info, format=fmt)
    with open(os.path.join(run_dir, "progress.csv"), "w") as f:
        f.write("step,update\n" + "".join(f"{s},{i}\n" for i, s in enumerate(progress_steps)))
    return run_dir


def test_plan_for_each_state_of_a_run_folder(tmp_path):
    root = str(tmp_path)
    config = lambda total: ReinforceConfig(units=4, total_steps=total)  # noqa: E731
    spec = lambda name, total: RunSpec(name, config(total))  # noqa: E731
    fake_run(root, "finished", 1000, [500, 1000], saved_step=1000)
    assert plan(spec("finished", 1000), root) is None
    interrupted = fake_run(root, "interrupted", 1000, [500], saved_step=500)
    assert plan(spec("interrupted", 1000), root) == ["--resume", interrupted]
    # killed after logging the last update but before checkpointing it: not finished
    late = fake_run(root, "late", 1000, [500, 1000], saved_step=500)
    assert plan(spec("late", 1000), root) == ["--resume", late]
    assert plan(spec("interrupted", 800), root) == ["--resume", interrupted, "--total-steps", "800"]
    assert plan(spec("interrupted", 400), root) is None  # past a lowered budget: finished
    assert plan(spec("finished", 2000), root) == ["--resume", os.path.join(root, "finished"), "--total-steps", "2000"]
    empty = fake_run(root, "empty", 1000, [])
    assert plan(spec("empty", 1000), root) == to_argv(
        ReinforceConfig(units=4, total_steps=1000, logdir=root, run_name="empty")
    )
    assert not os.path.exists(empty)
    assert plan(spec("new", 1000), root)[-1] == "new"


@pytest.mark.slow
def test_quick_experiment_then_relaunch_skips_then_resumes(tmp_path, capsys, monkeypatch):
    """The blog's experiment at its --quick size (one seed of 20k steps, through the launcher);
    launched again nothing retrains; asked for more steps a run continues."""
    import experiments.acrobot_gru_reinforce as acrobot

    monkeypatch.setenv("TF_XLA_FLAGS", without_cache_flag())  # the launcher's own cache, not the suite's

    root = str(tmp_path)
    quick = ["--quick", "--root", root, "--settings", "blog", "--seeds", "1"]
    assert acrobot.main(quick) == 0
    assert os.path.getsize(os.path.join(root, "episode_length.png")) > 0
    with open(os.path.join(root, "final.csv")) as f:
        rows = [line.split(",") for line in f.read().splitlines()[1:]]
    assert [r[0] for r in rows] == ["gru-s0"]
    for _, iterations, length, at_the_end in rows:  # Acrobot-v1 ends an episode after 500 steps at most
        assert int(iterations) >= 40 and 0 < float(length) <= 500 and 0 < float(at_the_end) <= 500
    run_dir = os.path.join(root, "gru-s0")
    assert run_folder.saved_step(run_dir) == 20_000
    assert os.listdir(os.path.join(root, "xla_cache"))  # the compiled programs, for later seeds and resumes
    stamp = os.path.getmtime(os.path.join(run_dir, "checkpoint.npz"))
    capsys.readouterr()
    assert acrobot.main(quick) == 0
    out = capsys.readouterr().out
    assert "gru-s0: finished, skipped" in out
    assert os.path.getmtime(os.path.join(run_dir, "checkpoint.npz")) == stamp
    # a resumed run keeps its saved config: only the new total matters
    assert launch([RunSpec("gru-s0", ReinforceConfig(total_steps=20500))], root) == {"gru-s0": 0}
    assert "resumed, exit 0" in capsys.readouterr().out
    assert run_folder.saved_step(run_dir) == 20_500


def test_each_launcher_line_gives_its_own_runs_time(tmp_path, capsys, monkeypatch):
    """One worker, a slow run then a quick one: the quick one's line says its own second, not the
    launch's (the time since the launcher started would count the slow run too)."""
    import time

    from derl_rnn.studies import launcher

    def fake_run(spec, root, env):
        time.sleep(1.6 if spec.name == "slow" else 0.1)
        return False, 0

    monkeypatch.setattr(launcher, "run_to_total", fake_run)
    specs = [RunSpec(name, ReinforceConfig(total_steps=1000)) for name in ("slow", "quick")]
    assert launch(specs, str(tmp_path), workers=1) == {"slow": 0, "quick": 0}
    lines = dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines())
    assert lines["slow"].startswith("trained, exit 0 (2 s; log ")
    assert lines["quick"].startswith("trained, exit 0 (0 s; log ")


def test_a_corrupt_run_folder_is_left_as_it_is_with_what_to_do(tmp_path, capsys):
    root = str(tmp_path)
    run_dir = fake_run(root, "corrupt", 1000, [500], saved_step=500)
    with open(os.path.join(run_dir, "checkpoint.npz"), "wb") as f:
        f.write(b"not a checkpoint")
    before = sorted(os.listdir(run_dir))
    assert launch([RunSpec("corrupt", ReinforceConfig(total_steps=1000))], root) == {"corrupt": 2}
    (line,) = capsys.readouterr().out.strip().splitlines()
    assert line.startswith("corrupt: ") and "checkpoint.npz" in line
    assert line.endswith(f"left as it is; remove {run_dir} to train it anew")
    assert sorted(os.listdir(run_dir)) == before


def test_launch_flags_reach_the_launcher_and_bad_ones_exit_2(monkeypatch, capsys):
    import importlib.util

    from derl_rnn.studies import experiment
    from derl_rnn.studies.launcher import launch_options

    p = experiment.parser("doc")
    args = p.parse_args(["--backend", "local", "--cpus-per-trial", "3", "--workers", "4"])
    assert launch_options(args) == dict(workers=4, backend="local", address="", cpus_per_trial=3)
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None if name == "ray" else find_spec(name))
    for argv, named in [
        (["--backend", "ray"], 'pip install -e ".[ray]"'),
        (["--backend", "slurm"], "'slurm'"),
        (["--address", "10.0.0.1"], "host:port"),
        (["--address", "auto"], "--address auto needs --backend ray"),
    ]:
        with pytest.raises(SystemExit) as stop:
            p.parse_args(argv)
        err = capsys.readouterr().err
        assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and named in err


def test_parallel_local_runs_get_cores_of_their_own_where_there_are_enough(monkeypatch, tmp_path):
    from derl_rnn.config import PPOConfig
    from derl_rnn.studies import launcher
    from derl_rnn.studies.runs import RunSpec, with_cpus

    spec = RunSpec("a", PPOConfig())
    assert with_cpus(spec, 3, [4, 5]).config.threads == 3 and with_cpus(spec, 3, [4, 5]).config.cores == "4,5"
    assert with_cpus(spec, None).config == spec.config  # the run's own --threads, the OS's cores
    own = RunSpec("b", PPOConfig(cores="1"))
    assert with_cpus(own, None, [0]).config.cores == "1"  # a run that names its cores keeps them
    monkeypatch.setattr(launcher.os, "sched_getaffinity", lambda pid: {0, 1})
    given = []
    monkeypatch.setattr(launcher, "run_to_total", lambda spec, root, env: given.append(spec.config.cores) or (False, 0))
    specs = [RunSpec(f"r{i}", PPOConfig(vec_env="async" if i == 3 else "auto")) for i in range(4)]
    launcher._local(specs, str(tmp_path), 2, None, {}, lambda *a: None)
    assert set(given) == {"0", "1", ""} and given.count("") == 1  # the run with env subprocesses is not pinned
    given.clear()
    launcher._local(specs[:2], str(tmp_path), 2, 2, {}, lambda *a: None)  # 2 runs of 2 cores on 2: the OS's
    launcher._local(specs[:2], str(tmp_path), 1, None, {}, lambda *a: None)  # 1 run on 2 cores: the OS's too
    assert given == ["", "", "", ""]


def test_the_launcher_names_the_signal_that_ended_a_run():
    from derl_rnn.studies.launcher import exit_said

    assert [exit_said(c) for c in (0, 130, -2, -9)] == ["exit 0", "exit 130", "killed by SIGINT", "killed by SIGKILL"]
