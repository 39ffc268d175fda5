"""Fault injection: runs killed at fixed points of their writes, Ctrl-C, a full disk, corrupt run
folders and the bad-input matrix. After each, what is left on disk must be what the README
promises: the last checkpoint intact, no partial file, a one-line error naming the culprit, and a
command that goes on from there."""

import contextlib
import hashlib
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import tests.toy_envs  # noqa: F401
from derl_rnn.config import PPOConfig
from derl_rnn.evaluate import main as evaluate
from derl_rnn.run import main
from derl_rnn.run_files import run_folder
from derl_rnn.run_files.logger import read_rows
from derl_rnn.system.files import KILL_POINT, TEMP_SUFFIX
from derl_rnn.system.stop_signals import DIE_WITH_PARENT, LAUNCHER_GONE, StopOnInterrupt
from tests.helpers import requires_extra

TINY = "--env CartPole-v1 --num-envs 2 --steps-per-env 32 --epochs 2 --minibatches 2 --policy gru --units 8".split()
STEP = 64  # env steps per update at TINY


def run(*args: str, kill_at: str = "", timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m derl_rnn.run ARGS`` in a subprocess, SIGKILLed at ``kill_at`` (files.KILL_POINT)."""
    env = {**os.environ, KILL_POINT: kill_at} if kill_at else None
    cmd = [sys.executable, "-m", "derl_rnn.run", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)


def our_lines(stderr: str) -> list[str]:
    """derl_rnn's own messages (TensorFlow's start-up lines aside)."""
    return [line for line in stderr.splitlines() if line.startswith("python -m derl_rnn.")]


def steps(run_dir) -> list[int]:
    return [int(r["step"]) for r in read_rows(os.path.join(run_dir, "progress.csv"))]


def saved_step(run_dir) -> int:
    return run_folder.saved_step(str(run_dir))


def snapshot(folder) -> dict[str, str]:
    """Every file under ``folder`` -> a hash of its bytes."""
    out = {}
    for parent, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(parent, name)
            with open(path, "rb") as f:
                out[os.path.relpath(path, folder)] = hashlib.sha1(f.read()).hexdigest()
    return out


def temporaries(folder) -> list[str]:
    return [name for name in os.listdir(folder) if name.endswith(TEMP_SUFFIX)]


def new_run(folder, total: int = 2 * STEP, *extra: str) -> list[str]:
    return [*TINY, *extra, "--total-steps", str(total), "--logdir", str(folder.parent), "--run-name", folder.name]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A tiny GRU run trained to 2 updates; tests copy it."""
    folder = tmp_path_factory.mktemp("finished") / "r"
    assert main(new_run(folder)) == 0
    return folder


@pytest.fixture
def copy(finished, tmp_path):
    return shutil.copytree(finished, tmp_path / "r")


@pytest.mark.slow
def test_a_run_killed_before_its_first_checkpoint_starts_over(tmp_path):
    folder, again = tmp_path / "r", tmp_path / "again"
    assert run(*new_run(folder), kill_at="checkpoint.npz").returncode == -signal.SIGKILL
    assert run_folder.is_started(str(folder)) and not run_folder.is_run(str(folder))
    shutil.copytree(folder, again)  # the same leftovers, to go on from with the same command
    assert main(["--resume", str(folder)]) == 0
    assert main(new_run(again)) == 0
    for f in (folder, again):
        assert steps(f) == [STEP, 2 * STEP] and saved_step(f) == 2 * STEP and temporaries(f) == []


@pytest.mark.slow
def test_a_kill_while_writing_a_checkpoint_keeps_the_previous_one(tmp_path):
    folder = tmp_path / "r"
    assert run(*new_run(folder, 4 * STEP), kill_at="checkpoint.npz:2").returncode == -signal.SIGKILL
    assert saved_step(folder) == STEP and temporaries(folder) == ["checkpoint.npz.tmp"]
    assert main(["--resume", str(folder)]) == 0
    assert steps(folder) == [STEP, 2 * STEP, 3 * STEP, 4 * STEP] and temporaries(folder) == []
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(folder / "tb"), {"tensors": 0}).Reload()  # the redone update is not a second point
    assert [e.step for e in events.Tensors("update")] == steps(folder)


@pytest.mark.slow
@pytest.mark.parametrize("file", ["config.json", "progress.csv"])
def test_a_kill_during_a_resumes_writes_loses_nothing(copy, file):
    before = snapshot(copy)
    killed = run("--resume", str(copy), "--total-steps", str(4 * STEP), kill_at=f"{file}:1")
    assert killed.returncode == -signal.SIGKILL
    after = snapshot(copy)
    assert after["checkpoint.npz"] == before["checkpoint.npz"] and after["progress.csv"] == before["progress.csv"]
    total = run_folder.read_config(str(copy)).total_steps  # either the old total or the new one, whole
    assert total == (2 * STEP if file == "config.json" else 4 * STEP)
    assert main(["--resume", str(copy), "--total-steps", str(4 * STEP)]) == 0
    assert steps(copy) == [STEP, 2 * STEP, 3 * STEP, 4 * STEP]


STOPS = {  # a signal, the flags of the run it stops, whether all its processes get it, its exit status
    "SIGINT": (signal.SIGINT, [], False, 130),  # SIGHUP takes the same path: below
    "SIGTERM with async envs": (signal.SIGTERM, ["--vec-env", "async"], False, 143),
    # a terminal's Ctrl-C, timeout(1), kill -- -PGID and schedulers signal the env processes too
    "SIGTERM to the group with async envs": (signal.SIGTERM, ["--vec-env", "async"], True, 143),
    "SIGINT to the group with async envs": (signal.SIGINT, ["--vec-env", "async"], True, 130),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", STOPS)
def test_a_stop_signal_ends_with_a_checkpoint_one_line_and_128_plus_its_number(tmp_path, name):
    signum, flags, group, code = STOPS[name]
    folder = tmp_path / "r"
    cmd = [sys.executable, "-m", "derl_rnn.run", *new_run(folder, 2000 * STEP, *flags)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=group)
    deadline = time.time() + 180
    while time.time() < deadline and not run_folder.is_run(str(folder)):
        time.sleep(0.1)
    if group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code and "Traceback" not in err, err  # the env subprocesses exit quietly too
    (line,) = our_lines(err)
    step = saved_step(folder)
    assert f"interrupted at step {step:,}; its checkpoint at step {step:,} is intact" in line
    assert line.endswith(f"--resume {folder}")
    assert steps(folder)[-1] == step and temporaries(folder) == []
    assert main(["--resume", str(folder), "--total-steps", str(step + STEP)]) == 0
    assert steps(folder) == list(range(STEP, step + 2 * STEP, STEP))


@pytest.mark.slow
def test_a_second_writer_is_refused_naming_the_first(copy, tmp_path, capsys):
    """Another process training in the folder (here: this one, holding its lock) stops a new run
    of that name and a resume with one line and exit 2; the launcher leaves the folder alone."""
    from derl_rnn.studies.launcher import launch
    from derl_rnn.studies.runs import RunSpec

    before, fresh = snapshot(copy), tmp_path / "fresh"  # a run before its first checkpoint, and one after
    locks = [run_folder.Lock(str(copy)), run_folder.Lock(str(fresh))]
    try:
        for argv in (new_run(fresh, 4 * STEP), ["--resume", str(copy), "--total-steps", str(4 * STEP)]):
            assert main(argv) == 2
            (line,) = capsys.readouterr().err.strip().splitlines()
            assert f"is in use: process {os.getpid()} trains in it" in line
        assert os.listdir(fresh) == [".lock"]  # nothing written
        empty = tmp_path / "launched" / "e"  # no checkpoint yet: a launcher would restart it from scratch
        empty.mkdir(parents=True)
        (empty / "config.json").write_text("{}")
        busy = run_folder.Lock(str(empty))
        status = launch([RunSpec("e", PPOConfig(total_steps=STEP))], str(tmp_path / "launched"), workers=1)
        assert status == {"e": 2} and (empty / "config.json").exists()
        busy.release()
    finally:
        for lock in locks:
            lock.release()
    assert snapshot(copy) == before
    assert main(["--resume", str(copy), "--total-steps", str(3 * STEP)]) == 0  # free again


def test_the_lock_dies_with_its_process(tmp_path):
    holder = (
        "import sys, time; from derl_rnn.run_files.run_folder import Lock; Lock(sys.argv[1]); print('held', flush=True)"
    )
    holder += "; time.sleep(60)"
    proc = subprocess.Popen([sys.executable, "-c", holder, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held" and run_folder.holder(str(tmp_path)) == proc.pid
    proc.kill()
    proc.wait()
    assert run_folder.holder(str(tmp_path)) is None
    run_folder.Lock(str(tmp_path)).release()


FAULTY = "env 0 of 2 (tests.toy_envs:Faulty-v0) "
ENV_FAULTS = {  # the user's env fails at its 105th step (mid-episode), the run's 210th (2 envs); the one line
    "raise": FAULTY + "raised in step(): RuntimeError: the simulator lost its connection",
    "nan": FAULTY + "returned a non-finite observation (nan at entry 1)",
    "shape": FAULTY + "returned an observation that does not fit its space",
    "nan-reward": FAULTY + "returned a non-finite reward (nan)",
    "nan-final": FAULTY + "returned a non-finite final observation of its ended episode (nan at entry 0)",
    "reward-shape": FAULTY + "returned a reward of shape (1,) (ndarray) from step(), not one number",
}


@pytest.mark.slow
@pytest.mark.parametrize("fault", ENV_FAULTS)
def test_an_env_fault_is_the_envs_one_line_with_the_checkpoint_to_go_on_from(tmp_path, capsys, fault):
    folder = tmp_path / "r"
    env = ["--env", "tests.toy_envs:Faulty-v0", "--env-kwargs", json.dumps({"fault": fault, "at": 105})]
    assert main(new_run(folder, 8 * STEP, *env)) == 1
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("python -m derl_rnn.run")]
    assert ENV_FAULTS[fault] in line and "(at step 210; traceback in" in line, line
    step = saved_step(folder)  # every env steps 32 a update: the 4th update meets the fault
    assert step == 3 * STEP and f"its checkpoint at step {step:,} is intact; continue with" in line
    assert "Traceback" in (folder / "error.log").read_text()


ASYNC_FAULTS = {  # both envs fail at once, and each is in a subprocess of its own
    "raise": "of 2 (tests.toy_envs:Faulty-v0) raised in step(): RuntimeError: the simulator lost its connection",
    "shape": "an env of 2 (tests.toy_envs:Faulty-v0) returned an observation that does not fit its space",
    "reward-shape": "of 2 (tests.toy_envs:Faulty-v0) returned a reward of shape (1,) (ndarray) from step()",
    "die": "the subprocesses of envs 0, 1 of 2 (tests.toy_envs:Faulty-v0) ended (exit statuses 1, 1) in step() "
    "without an exception",
}


@pytest.mark.slow
@pytest.mark.parametrize("fault", ASYNC_FAULTS)
def test_an_env_fault_in_a_subprocess_is_the_envs_one_line_too(tmp_path, capsys, fault):
    folder = tmp_path / "r"
    env = ["--env", "tests.toy_envs:Faulty-v0", "--env-kwargs", json.dumps({"fault": fault, "at": 105})]
    assert main(new_run(folder, 8 * STEP, *env, "--vec-env", "async")) == 1
    err = capsys.readouterr().err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("python -m derl_rnn.run")]
    assert ASYNC_FAULTS[fault] in line and "(at step 210; traceback in" in line, line
    assert "Traceback" not in err and "Worker" not in err  # gymnasium's own log of it stays out
    assert f"its checkpoint at step {3 * STEP:,} is intact" in line
    log = (folder / "error.log").read_text()
    assert fault not in ("raise", "reward-shape") or "in the env's subprocess:" in log


@pytest.mark.parametrize("fault", ["nan", "nan-reward", "nan-final"])
def test_an_envs_non_finite_number_is_stopped_before_the_statistics_see_it(fault):
    from derl_rnn.envs.backends.base import EnvError
    from tests.helpers import trainer

    env = ["--env", "tests.toy_envs:Faulty-v0", "--env-kwargs", json.dumps({"fault": fault, "at": 3})]
    t = trainer(*TINY, *env, "--jit", "false")
    t.runner.reset(seed=0)
    with pytest.raises(EnvError, match=r"env 0 of 2 \(tests.toy_envs:Faulty-v0\) returned a non-finite") as e:
        t.runner.collect(8, first_step=64)
    assert e.value.step == 64 + 3 * 2  # the run's step once its envs' third step is done
    for rms in (*t.obs_norm.rms.values(), t.reward_scaler.rms):
        assert np.isfinite(rms.mean).all() and np.isfinite(rms.var).all()


def test_an_ended_episodes_non_finite_return_is_the_envs():
    from derl_rnn.envs.backends.base import EnvError
    from derl_rnn.envs.pipeline import TrainingStep
    from tests.helpers import trainer

    t = trainer(*TINY, "--jit", "false")
    obs, flags = np.zeros((2, 4), np.float32), np.array([False, True])
    s = TrainingStep(obs, np.ones(2), flags, np.zeros(2, bool), obs, np.array([0.0, np.inf]), np.array([0, 9]))
    with pytest.raises(
        EnvError, match=r"env 1 of 2 \(CartPole-v1\) returned a non-finite return of its ended episode \(inf\)"
    ):
        t.envs._check(s, flags)


def test_a_non_finite_first_observation_is_the_envs_reset(capsys, tmp_path):
    env = ["--env", "tests.toy_envs:Faulty-v0", "--env-kwargs", json.dumps({"fault": "nan-reset", "at": 0})]
    assert main(new_run(tmp_path / "r", 2 * STEP, *env, "--jit", "false")) == 1
    (line,) = our_lines(capsys.readouterr().err)
    assert FAULTY + "returned a non-finite observation from reset() (inf at entry 0) (at step 0;" in line, line


def test_a_resume_after_the_envs_observation_grew_names_the_observation(tmp_path, capsys, monkeypatch):
    from tests import toy_envs
    from tests.helpers import saved_run

    run_dir = saved_run(tmp_path / "r", "--env", "tests.toy_envs:Growing-v0", "--policy", "gru", "--units", "8")
    monkeypatch.setattr(toy_envs.Growing, "extra", 1)
    before = snapshot(tmp_path)
    assert main(["--resume", run_dir]) == 2
    (line,) = our_lines(capsys.readouterr().err)
    assert "was trained on an observation of shape (2,), and the env now gives (3,)" in line, line
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(
    "env, needle",
    [
        ("NoSuchEnv-v9", "unknown env 'NoSuchEnv-v9' (Environment `NoSuchEnv` doesn't exist.)"),
        ("MiniGrid-MemoryS7-v0", "until its package minigrid is imported; give --env minigrid:MiniGrid-MemoryS7-v0"),
        ("tests.no_such_module:Env-v0", "its module 'tests.no_such_module' cannot be imported"),
    ],
)
def test_an_unknown_env_is_refused_before_tensorflow_loads(tmp_path, env, needle):
    if env.startswith("MiniGrid"):
        requires_extra("minigrid", "minigrid")
    code = (
        "import sys; from derl_rnn.run import main; code = main(sys.argv[1:]); print(code, 'tensorflow' in sys.modules)"
    )
    argv = ["--env", env, "--logdir", str(tmp_path / "runs")]
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["2", "False"] and len(out.stderr.splitlines()) == 1 and needle in out.stderr, out
    assert not (tmp_path / "runs").exists()


def test_the_python_api_names_the_package_that_registers_an_env(tmp_path):
    """``derl_rnn.train`` reaches ``make_base_env`` without the command line's check: the same hint
    (in a fresh process: this one may have imported minigrid, which registers the id)."""
    if importlib.util.find_spec("minigrid") is None:
        pytest.skip("needs the minigrid extra")
    code = (
        "from derl_rnn.envs.make import make_base_env; from derl_rnn.envs.spec import EnvSpec\n"
        "try: make_base_env(EnvSpec('MiniGrid-MemoryS7-v0'))\nexcept ValueError as e: print(e)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "give --env minigrid:MiniGrid-MemoryS7-v0" in out.stdout, out


def test_the_export_takes_the_envs_own_dtype(tmp_path):
    import tensorflow as tf

    from derl_rnn.analysis.agent import Agent
    from derl_rnn.export import main as export
    from tests.helpers import saved_run

    run_dir = saved_run(tmp_path / "r", "--policy", "gru", "--units", "8")  # InvertedPendulum-v5 observes float64
    assert export([run_dir, str(tmp_path / "out")]) == 0
    model = tf.saved_model.load(str(tmp_path / "out"))
    obs = np.linspace(-0.5, 0.5, 4)[None]
    action, _ = model.step(obs, model.initial_state(1))
    assert obs.dtype == np.float64 and action.numpy()[0] == pytest.approx(Agent.load(run_dir).act(obs[0])[0], abs=1e-6)


@pytest.mark.parametrize("wiring", ["autoncp", "ncp"])
def test_a_wiring_without_arguments_takes_its_motor_neurons_from_the_action(wiring):
    from derl_rnn.cells.wiring import make_wiring
    from derl_rnn.trainer import WIRED_LTC
    from tests.helpers import trainer

    t = trainer("--policy", "ltc", "--units", "19", "--wiring", wiring, "--num-envs", "2")
    chosen = {"autoncp": {"output_size": 1}, "ncp": {"motor_neurons": 1, "inter_neurons": 11, "command_neurons": 7}}
    assert chosen[wiring].items() <= t.cfg.wiring_args.items()  # config.json is written from t.cfg
    assert t.notes[0].startswith(f"--wiring {wiring}: {{") and "from the action's size 1 and --units 19" in t.notes[0]
    assert t.notes[1] == WIRED_LTC  # the wired ltc does not learn the report's task, where cfc does
    ncps = make_wiring(19, 4, "autoncp", output_size=1)  # ncp's defaults draw AutoNCP's wiring
    ours = make_wiring(19, 4, **t.cfg.wiring_spec)
    assert (ours.adjacency == ncps.adjacency).all() and (ours.sensory == ncps.sensory).all()
    t.envs.close()


@pytest.mark.slow
def test_a_killed_launcher_takes_its_run_with_it(tmp_path):
    """SIGKILL to the launcher: its run is told (once per launcher thread that exits), stops after its
    update with a checkpoint, and leaves the folder free."""
    script = (
        "import sys; from derl_rnn.config import PPOConfig; from derl_rnn.studies.launcher import launch; "
        "from derl_rnn.studies.runs import RunSpec; "
        f"cfg = PPOConfig(env='CartPole-v1', num_envs=2, steps_per_env=32, total_steps={4000 * STEP}); "
        "launch([RunSpec('r', cfg)], sys.argv[1], workers=1)"
    )
    launcher = subprocess.Popen([sys.executable, "-c", script, str(tmp_path)], stdout=subprocess.DEVNULL)
    folder = tmp_path / "r"
    deadline = time.time() + 180
    while time.time() < deadline and not run_folder.is_run(str(folder)):
        time.sleep(0.1)
    assert run_folder.holder(str(folder)) not in (None, launcher.pid)  # its run trains
    launcher.kill()
    launcher.wait()
    while time.time() < deadline and run_folder.holder(str(folder)) is not None:
        time.sleep(0.1)
    assert run_folder.holder(str(folder)) is None
    log = (tmp_path / "r.log").read_text()
    assert "the launcher is gone: stopping after this update with a checkpoint" in log, log
    assert "interrupted" in log and "continue with" in log, log
    assert steps(folder)[-1] == saved_step(folder) and temporaries(folder) == []


@pytest.mark.slow
def test_ctrl_c_stops_a_studys_runs_with_their_checkpoints_and_starts_no_other(tmp_path):
    """A terminal's Ctrl-C (SIGINT to the launcher's process group): the launcher passes it to its
    running run once, which stops after its update with a checkpoint; the queued runs do not start."""
    script = (
        "import argparse, sys; from derl_rnn.config import PPOConfig; from derl_rnn.studies.runs import RunSpec; "
        "from derl_rnn.studies.experiment import train_groups; "
        "args = argparse.Namespace(workers=1, backend='local', address='', cpus_per_trial=None); "
        f"cfg = lambda s: PPOConfig(env='CartPole-v1', num_envs=2, steps_per_env=32, total_steps={4000 * STEP}, "
        "seed=s); "
        "train_groups(args, sys.argv[1], {'g': [RunSpec(f'r{s}', cfg(s)) for s in range(3)]})"
    )
    launcher = subprocess.Popen(
        [sys.executable, "-c", script, str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # a terminal's foreground job: a suite started in the background (`pytest &`) ignores
        # SIGINT, its children inherit that, and Python then never raises KeyboardInterrupt
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    folder = tmp_path / "r0"
    deadline = time.time() + 180
    while time.time() < deadline and not (run_folder.is_run(str(folder)) and steps(folder)):
        time.sleep(0.1)
    os.killpg(launcher.pid, signal.SIGINT)
    try:
        out, _ = launcher.communicate(timeout=120)
    except subprocess.TimeoutExpired:  # its runs stop with it (the launcher's death is their signal)
        launcher.kill()
        raise
    assert launcher.returncode == 130, out
    assert "interrupted: the runs in flight stop with their checkpoints and no other starts" in out
    assert "r0: trained, exit 130" in out and not (tmp_path / "r1").exists()
    log = (tmp_path / "r0.log").read_text()
    assert "Ctrl-C: stopping after this update with a checkpoint" in log and "Ctrl-C again" in log
    assert "interrupted" in log and steps(folder)[-1] == saved_step(folder) and run_folder.holder(str(folder)) is None


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_the_second_stop_signal_stops_at_once(signum):
    # a terminal's foreground job: the signal at its default action, whatever the suite inherited
    # (under nohup SIGHUP comes in ignored, and stays so: the test below)
    inherited = signal.signal(signum, signal.SIG_DFL)
    try:
        with StopOnInterrupt() as stop:
            os.kill(os.getpid(), signum)
            assert stop.requested and stop.signum == signum
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signum)
                time.sleep(1)  # the handler runs between bytecodes; this gives it a place to
    finally:
        signal.signal(signum, inherited)


def test_a_run_under_nohup_outlives_its_terminals_sighup_and_still_stops_on_the_others():
    ignored = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # what nohup hands the run
    try:
        with StopOnInterrupt() as stop:
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(0.1)
            assert not stop.requested
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop.requested and stop.signum == signal.SIGTERM
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, ignored)


def test_the_launchers_death_told_again_is_one_request():
    """Linux sends the parent-death signal once for each of the launcher's threads that exits."""
    with StopOnInterrupt() as stop:
        for _ in range(3):
            os.kill(os.getpid(), LAUNCHER_GONE)
            time.sleep(0.05)
        assert stop.requested and stop.signum == LAUNCHER_GONE
        with pytest.raises(KeyboardInterrupt):  # a stop asked for after it still stops at once
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)


@pytest.mark.skipif(sys.platform != "linux", reason="the parent-death signal is Linux's")
@pytest.mark.parametrize("launcher_waits", [True, False])
def test_a_launcher_gone_before_its_run_asks_to_die_with_it_still_takes_the_run(tmp_path, launcher_waits):
    """A run asks for the parent-death signal only after its start-up; a launcher killed before
    that has already left it to init, which the request alone would never tell."""
    out = tmp_path / "run.txt"
    run = (
        "import time; from derl_rnn.system.stop_signals import die_with_parent; "
        f"time.sleep(1); die_with_parent(); open({str(out)!r}, 'w').write('went on')"
    )
    launcher = (
        "import os, subprocess, sys; "
        f"child = subprocess.Popen([sys.executable, '-c', {run!r}], env={{**os.environ, {DIE_WITH_PARENT!r}: "
        f"str(os.getpid())}}); print(child.pid); {'child.wait()' if launcher_waits else 'pass'}"
    )
    pid = int(subprocess.run([sys.executable, "-c", launcher], capture_output=True, text=True, timeout=60).stdout)
    deadline = time.time() + 60
    while time.time() < deadline and os.path.exists(f"/proc/{pid}"):  # init reaps the orphan
        time.sleep(0.1)
    assert out.exists() == launcher_waits


@contextlib.contextmanager
def small_disk(folder, size: str = "1m", options: str = ""):
    """A tmpfs of ``size`` mounted at ``folder``; skips where mounting is not allowed."""
    os.makedirs(folder)
    mount = ["mount", "-t", "tmpfs", "-o", f"size={size}{options}", "tmpfs", str(folder)]
    if subprocess.run(mount, capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)])


def fill(disk, leave: int) -> None:
    """Leave ``leave`` bytes free on ``disk``."""
    free = shutil.disk_usage(disk).free
    with open(os.path.join(disk, "filler"), "wb") as f:
        f.write(b"\0" * max(free - leave, 0))


@pytest.mark.slow
def test_a_full_disk_is_one_line_and_keeps_the_last_checkpoint(finished, tmp_path):
    with small_disk(tmp_path / "disk") as disk:
        folder = shutil.copytree(finished, disk / "r")
        fill(disk, leave=os.path.getsize(folder / "checkpoint.npz") // 2)  # room for the logs, not a checkpoint
        out = run("--resume", str(folder), "--total-steps", str(4 * STEP))
        assert out.returncode == 1
        (line,) = our_lines(out.stderr)
        assert f"No space left on device: '{folder}/checkpoint.npz'" in line
        assert f"its checkpoint at step {2 * STEP} is intact; continue with:" in line
        assert saved_step(folder) == 2 * STEP and temporaries(folder) == []
        os.remove(disk / "filler")
        assert main(["--resume", str(folder)]) == 0 and saved_step(folder) == 4 * STEP


@pytest.mark.slow
def test_a_full_disk_before_anything_is_written(tmp_path):
    with small_disk(tmp_path / "disk", "64k") as disk:
        fill(disk, leave=0)
        out = run(*new_run(disk / "r"))
        assert out.returncode == 1
        (line,) = our_lines(out.stderr)
        assert "No space left on device" in line and "run the same command again" in line
        assert not os.path.exists(disk / "r" / "config.json") and temporaries(disk / "r") == []


def test_a_read_only_logdir_is_one_line_and_exit_2(tmp_path, capsys):
    with small_disk(tmp_path / "ro", "64k", ",ro") as disk:
        assert main(new_run(disk / "r")) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert line.endswith(f"--logdir {str(disk)!r}: {str(disk)!r} cannot be written")


def truncate(path) -> None:
    with open(path, "rb") as f:
        data = f.read()
    with open(path, "wb") as f:
        f.write(data[: len(data) // 2])


CORRUPTIONS = {
    "checkpoint cut in half": ("checkpoint.npz", truncate),
    "checkpoint empty": ("checkpoint.npz", lambda p: open(p, "wb").close()),
    "checkpoint of another policy": (
        "checkpoint.npz",
        lambda p: np.savez(
            p, **{"format": np.array(2), "policy/0": np.zeros(3), "info": np.array(json.dumps({"step": 64}))}
        ),
    ),
    "config empty": ("config.json", lambda p: open(p, "w").close()),
    "config not JSON": ("config.json", lambda p: open(p, "w").write("{units: 5")),
    "config a list": ("config.json", lambda p: open(p, "w").write("[1, 2]")),
    "config with a bad value": (
        "config.json",
        lambda p: open(p, "w").write('{"alg": "ppo", "format": 4, "units": -4}'),
    ),
    "config with an unknown key": (
        "config.json",
        lambda p: open(p, "w").write('{"alg": "ppo", "format": 4, "colour": 1}'),
    ),
}


@pytest.mark.parametrize("case", CORRUPTIONS)
@pytest.mark.parametrize("command", ["run --resume", "evaluate"])
def test_a_corrupt_file_is_named_in_one_line_and_nothing_changes(copy, capsys, case, command):
    name, corrupt = CORRUPTIONS[case]
    corrupt(copy / name)
    before = snapshot(copy)
    try:
        code = main(["--resume", str(copy)]) if command == "run --resume" else evaluate([str(copy), "--runs", "1"])
    except SystemExit as e:
        code = e.code
    lines = our_lines(capsys.readouterr().err)
    assert code == 2 and len(lines) == 1 and str(copy / name) in lines[0], lines
    assert snapshot(copy) == before


@pytest.mark.slow
def test_an_older_config_json_resumes_with_the_new_fields_defaults(copy):
    """The flat form of earlier versions, without fields added since."""
    saved = json.loads((copy / "config.json").read_text())
    flat = {k: v for k, v in saved.items() if k not in ("ode", "preset", "clip_vloss")} | saved["ode"]
    (copy / "config.json").write_text(json.dumps(flat))
    assert main(["--resume", str(copy), "--total-steps", str(3 * STEP)]) == 0
    assert steps(copy) == [STEP, 2 * STEP, 3 * STEP]


def test_non_finite_actions_are_blamed_on_acting():
    from tests.helpers import trainer

    t = trainer(*TINY)
    t.runner.reset(seed=0)
    for v in t.policy.trainable_variables:  # a diverged cell: its state, and so its value, turn NaN
        v.assign(np.full(v.shape, np.nan, np.float32))
    with pytest.raises(FloatingPointError, match="non-finite state, value while acting"):
        t.runner.collect(4)


@pytest.mark.slow
def test_reinforce_ends_exactly_on_its_total(tmp_path):
    """Envs play episodes of different lengths; the last update cuts some short to end on the total."""
    flags = "--alg reinforce --env CartPole-v1 --num-envs 3 --units 4 --total-steps 99 --steps-per-env 200"
    assert main([*flags.split(), "--logdir", str(tmp_path), "--run-name", "r"]) == 0
    assert saved_step(tmp_path / "r") == 99 == steps(tmp_path / "r")[-1]


# The bad-input matrix: exit status 2, one line naming the value, nothing written. {run} is a
# finished run folder (which must not change), {file} a plain file.
BAD_RUNS = [
    (["--alg", "a2c"], "'a2c'"),
    (["--policy", "transformer"], "'transformer'"),
    (["--env", "NoSuchEnv-v9"], "'NoSuchEnv-v9'"),
    (["--env", "tests.toy_envs:CountdownMulti-v0"], "action space Tuple(Discrete(2), Discrete(2)) is not supported"),
    (["--env", "tests.toy_envs:CountdownGrid-v0"], "MultiDiscrete([[2 3] [4 5]]) of shape (2, 2) is not supported"),
    (["--num-envs", "0"], "--num-envs must be >= 1, got 0"),
    (["--num-envs", "1.5"], "'1.5'"),
    (["--units", "0"], "--units must be >= 1, got 0"),
    (["--vec-env", "envpool", "--env", "tests.toy_envs:Countdown-v0"], "EnvPool"),
    (["--vec-env", "mujoco", "--env", "CartPole-v1"], "--vec-env mujoco steps InvertedPendulum-v5"),
    (["--vec-env", "workers"], "--vec-env 'workers' is unknown; choose from auto, serial, async, envpool, mujoco"),
    (["--threads", "-1"], "--threads must be >= 0, got -1"),
    (["--cores", "0-3"], "--cores '0-3' is not a comma-separated list"),
    (["--cores", "999"], "--cores 999: this process may run on cores"),
    (["--total-steps", "-5"], "--total-steps must be >= 1"),
    (["--total-steps", "1000"], "not a multiple of --num-envs 16"),
    (["--seq-len", "100", "--steps-per-env", "64"], "--seq-len 100 is longer than --steps-per-env 64"),
    (["--num-envs", "2", "--steps-per-env", "10000000000", "--total-steps", "20000000000"], "GB free"),
    (["--run-name", "x" * 300], "--run-name is 300 bytes long; a folder name takes at most 255"),
    (["--gamma", "2"], "--gamma must be <= 1, got 2"),
    (["--gamma", "nan"], "--gamma must be finite"),
    (["--gae-lambda", "1.5"], "--gae-lambda must be <= 1, got 1.5"),
    (["--lr", "inf"], "--lr must be finite"),
    (["--lr", "0"], "--lr must be > 0"),
    (["--lr", "abc"], "'abc'"),
    (["--ent-coef", "inf"], "--ent-coef must be finite"),
    (["--clip", "-0.1"], "--clip must be > 0"),
    (["--max-grad-norm", "nan"], "--max-grad-norm must be finite"),
    (["--seed", "-1"], "--seed must be >= 0, got -1"),
    (["--solver", "midpoint", "--policy", "ltc"], "--solver 'midpoint' is unknown"),
    (["--policy", "mlp", "--solver", "bogus"], "--solver 'bogus' is unknown"),
    (["--policy", "ltc", "--solver", "semi_implicit", "--grad", "adjoint"], "semi_implicit"),
    (["--policy", "mlp", "--solver", "dopri"], "--solver has no effect here"),
    (["--policy", "gru", "--unfolds", "3"], "--unfolds has no effect here"),
    (["--policy", "cfc", "--grad", "adjoint"], "--grad has no effect here"),
    (["--policy", "ltc", "--rtol", "0.1"], "--rtol has no effect here"),
    (["--control-penalty", "0.5"], "--control-penalty has no effect here"),
    (["--alg", "reinforce", "--vf-coef", "1"], "--vf-coef has no effect here"),
    (["--preset", "fastest"], "--preset 'fastest' is unknown"),
    (["--preset", "cartpole-report", "--alg", "reinforce"], "is for --alg ppo"),
    (["--norm-obs", "maybe"], "'maybe'"),
    (["--mask-obs", "7"], "index 7"),
    (["--reward", "bogus"], "'bogus'"),
    (["--critic", "none"], "--critic none"),
    (["--wiring", "autoncp"], "--wiring has no effect here: it applies to cfc, ltc and ltc_synaptic"),
    (["--policy", "ltc_synaptic", "--wiring", "ncps"], "'ncps'"),
    (["--policy", "ltc_synaptic", "--wiring", "autoncp", "--wiring-args", '{{"outputs": 1}}'], "do not fit --wiring"),
    (["--run-name", "../escape"], "--run-name must be a plain folder name"),
    (["--run-name", "/tmp/abs"], "--run-name must be a plain folder name"),
    (["--run-name", "a/b"], "--run-name must be a plain folder name"),
    (["--logdir", "{file}"], "is not a folder"),
    (["--logdir", "{file}/sub"], "is not a folder"),
    (["--resume", "/tmp/definitely-not-a-run"], "not a run folder"),
    (["--resume", "{run}", "--lr", "0.1"], "--lr cannot change when resuming"),
    (["--resume", "{run}", "--alg", "reinforce"], "--alg reinforce cannot change when resuming"),
    (["--resume", "{run}", "--total-steps", "-5"], "--total-steps must be >= 1"),
    (["--resume", "{run}", "--total-steps", "65"], "not a multiple of --num-envs 2"),
    (["--resume", "{run}", "--total-steps", "64"], "is below the step 128"),
    (["--resume", "{run}/progress.csv:gone"], "progress.csv is missing, before the checkpoint's step 128"),
    (["--resume", "{run}/progress.csv:short"], "progress.csv ends at step 64, before the checkpoint's step 128"),
]


@pytest.mark.parametrize("flags, needle", BAD_RUNS, ids=[" ".join(f) for f, _ in BAD_RUNS])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(copy, tmp_path, capsys, flags, needle):
    logdir, plain = tmp_path / "runs", tmp_path / "plain-file"
    plain.write_text("not a folder")
    before = snapshot(tmp_path)
    flags = [f.format(run=copy, file=plain) for f in flags]
    if flags[-1].endswith(("progress.csv:gone", "progress.csv:short")):  # a curve lost beside an intact tb/
        path, how = flags[-1].rsplit(":", 1)
        rows = open(path).read().splitlines(keepends=True)
        if how == "gone":
            os.remove(path)
        else:
            open(path, "w").write("".join(rows[:-1]))
        flags[-1], before = str(copy), snapshot(tmp_path)
    try:
        code = main(flags if {"--logdir", "--resume"} & set(flags) else [*flags, "--logdir", str(logdir)])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert snapshot(tmp_path) == before and not logdir.exists()


BAD_EVALUATIONS = [
    (["/tmp/definitely-not-a-run"], "not a run folder"),
    (["{run}", "--runs", "0"], "'0' is not a whole number >= 1"),
    (["{run}", "--steps", "-3"], "'-3'"),
    (["{run}", "--seed", "x"], "'x'"),
    (["{run}", "--bogus"], "--bogus"),
    ([], "RUN_DIR"),
]


def test_a_suggestion_never_repeats_the_value_given():
    from derl_rnn.config import PPOConfig

    with pytest.raises(ValueError, match=r"use 16$"):
        PPOConfig(total_steps=8, num_envs=16)
    with pytest.raises(ValueError, match=r"use 32 or 48$"):
        PPOConfig(total_steps=40, num_envs=16)


@pytest.mark.parametrize("flags, needle", BAD_EVALUATIONS, ids=[" ".join(f) for f, _ in BAD_EVALUATIONS])
def test_bad_evaluations_are_one_line_exit_2(copy, capsys, flags, needle):
    before = snapshot(copy)
    try:
        code = evaluate([f.format(run=copy) for f in flags])
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert snapshot(copy) == before
