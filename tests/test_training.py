"""End to end: seeded determinism, checkpoint round trips, resume after SIGKILL, and runs that learn."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from derl_rnn.analysis.frozen_policy import load_policy
from derl_rnn.run import main
from derl_rnn.run_files import run_folder
from derl_rnn.run_files.logger import WALL_CLOCK

TINY = ["--env", "CartPole-v1", "--num-envs", "2", "--steps-per-env", "32", "--epochs", "2", "--minibatches", "2"]


def rows(run_dir):
    with open(os.path.join(run_dir, "progress.csv")) as f:
        return list(csv.DictReader(f))


def without_wall_clock(table):
    return [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in table]


def train(tmp_path, name: str, flags: str) -> int:
    """``main`` on ``flags`` (one string) into ``tmp_path/name``."""
    return main([*flags.split(), "--logdir", str(tmp_path), "--run-name", name])


@pytest.mark.slow
def test_same_seed_same_numbers(tmp_path):
    gru = " ".join(TINY) + " --policy gru --units 8 --total-steps 256"
    for name in ("a", "b"):
        assert train(tmp_path, name, gru + " --seed 3") == 0
    a, b = rows(tmp_path / "a"), rows(tmp_path / "b")
    assert len(a) == 4 and without_wall_clock(a) == without_wall_clock(b)
    assert train(tmp_path, "c", gru + " --seed 4") == 0
    assert without_wall_clock(rows(tmp_path / "c")) != without_wall_clock(a)


@pytest.mark.slow
def test_the_number_of_threads_and_the_cores_change_no_number(tmp_path):
    """Each run in a process of its own: TensorFlow fixes its thread pools with its first op."""
    flags = [*TINY, "--policy", "gru", "--units", "8", "--total-steps", "256", "--logdir", str(tmp_path)]
    for where in (["--threads", "1"], ["--threads", "2", "--cores", "0"]):
        run = [sys.executable, "-m", "derl_rnn.run", *flags, *where, "--run-name", where[1]]
        subprocess.run(run, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert without_wall_clock(rows(tmp_path / "1")) == without_wall_clock(rows(tmp_path / "2"))
    with np.load(tmp_path / "1" / "checkpoint.npz") as one, np.load(tmp_path / "2" / "checkpoint.npz") as two:
        assert one.files == two.files
        for key in one.files:
            np.testing.assert_array_equal(one[key], two[key], err_msg=key)


def test_threads_set_after_tensorflow_started_stay_as_they_were_with_a_note(capsys):
    import tensorflow as tf

    from derl_rnn.system.cpu import use_threads

    tf.constant(1.0) + 1.0  # TensorFlow has started (the suite's conftest gave it 1 thread of each)
    use_threads(3)
    assert "--threads 3 not applied" in capsys.readouterr().err
    assert tf.config.threading.get_inter_op_parallelism_threads() == 1
    use_threads(1)
    assert capsys.readouterr().err == ""


def test_cores_confine_every_thread_of_the_process():
    from derl_rnn.system.cpu import use_cores

    threads = lambda: [int(t) for t in os.listdir("/proc/self/task")]  # noqa: E731
    before = {t: os.sched_getaffinity(t) for t in threads()}
    try:
        core = min(before[os.getpid()])
        use_cores(str(core))
        assert {frozenset(os.sched_getaffinity(t)) for t in before if t in threads()} == {frozenset({core})}
    finally:
        for t, cores in before.items():
            os.sched_setaffinity(t, cores)


@pytest.mark.slow
def test_saved_policy_loads_without_the_trainer(tmp_path):
    from tests.helpers import trainer

    run_dir = str(tmp_path)
    t = trainer(*TINY, "--policy", "lstm", "--units", "8", run_dir=run_dir)
    t.runner.reset(seed=0)
    t.alg.update(t.alg.prepare(t.runner.collect(32)), 0.0, t.rng)  # weights and stats move off init
    from derl_rnn.run_files.run_folder import write_config, write_spaces

    write_config(t.cfg, run_dir)
    write_spaces(run_dir, t.envs.single_observation_space, t.envs.single_action_space)
    t.save()
    policy, obs_norm, cfg = load_policy(run_dir)
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    state = np.random.default_rng(1).normal(size=(5, policy.state_size)).astype(np.float32)
    for a, b in zip(t.policy.step(obs, state), policy.step(obs, state)):
        np.testing.assert_array_equal(a.numpy(), b.numpy())
    np.testing.assert_array_equal(obs_norm.rms[""].mean, t.obs_norm.rms[""].mean)
    assert obs_norm.rms[""].count == t.obs_norm.rms[""].count and obs_norm.rms[""].count > 1
    assert cfg.policy == "lstm"


@pytest.mark.slow
def test_resume_after_sigkill_reaches_the_requested_steps_with_a_continuous_curve(tmp_path):
    run_dir = tmp_path / "r"
    flags = [*TINY, *"--policy gru --units 8 --total-steps 6400".split(), "--logdir", str(tmp_path), "--run-name", "r"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "derl_rnn.run", *flags], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 120
    while time.time() < deadline and not (run_folder.is_run(str(run_dir)) and len(rows(run_dir)) >= 3):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = [int(r["step"]) for r in rows(run_dir)]
    assert 0 < done[-1] < 6400, "the kill should land mid-run"
    assert main(["--resume", str(run_dir)]) == 0
    steps = [int(r["step"]) for r in rows(run_dir)]
    assert steps[-1] == 6400
    assert steps == list(range(64, 6401, 64))  # one row per update, none lost, none repeated
    updates = [int(r["update"]) for r in rows(run_dir)]
    assert updates == list(range(1, 101))


@pytest.mark.slow
def test_resume_can_extend_total_steps_but_not_change_other_flags(tmp_path, capsys):
    flags = TINY + ["--total-steps", "128", "--logdir", str(tmp_path), "--run-name", "r"]
    assert main(flags) == 0
    with pytest.raises(SystemExit) as stop:
        main(["--resume", str(tmp_path / "r"), "--lr", "0.1"])
    assert stop.value.code == 2 and "--lr cannot change when resuming" in capsys.readouterr().err
    assert main(["--resume", str(tmp_path / "r"), "--total-steps", "256", "--vec-env", "async"]) == 0
    assert [int(r["step"]) for r in rows(tmp_path / "r")] == [64, 128, 192, 256]
    assert json.load(open(tmp_path / "r" / "config.json"))["vec_env"] == "async"  # where its envs now step


@pytest.mark.slow
def test_ppo_learns_cartpole_on_a_small_budget(tmp_path):
    flags = "--env CartPole-v1 --policy mlp --num-envs 4 --steps-per-env 128 --epochs 4 --minibatches 4 --lr 0.001"
    assert train(tmp_path, "r", flags + " --ent-coef 0.01 --total-steps 30000") == 0
    curve = [float(r["episode_return"]) for r in rows(tmp_path / "r")]  # mean of the last 20 episodes
    assert curve[0] < 40 and max(curve) > 150 and curve[-1] > 100, curve


@pytest.mark.slow
def test_reinforce_gru_learns_cartpole_on_a_small_budget(tmp_path):
    flags = "--alg reinforce --env CartPole-v1 --num-envs 4 --gamma 0.99 --total-steps 30000"
    assert train(tmp_path, "r", flags) == 0
    curve = [float(r["episode_return"]) for r in rows(tmp_path / "r")]
    assert curve[0] < 40 and max(curve) > 100 and curve[-1] > 80, curve


@pytest.mark.slow
def test_non_finite_update_stops_with_a_clear_error():
    from tests.helpers import trainer

    t = trainer(*TINY, "--policy", "gru", "--units", "8")
    t.runner.reset(seed=0)
    batch = t.alg.prepare(t.runner.collect(8))
    t.policy.v_head.kernel.assign(np.full(t.policy.v_head.kernel.shape, np.nan, np.float32))
    with pytest.raises(FloatingPointError, match="non-finite .*value_loss.* no checkpoint"):
        t.alg.update(batch, 0.0, t.rng)


@pytest.mark.slow
def test_the_python_entry_point_trains_like_the_command_line(tmp_path):
    """``derl_rnn.train(config)`` gives the run the same flags give."""
    import derl_rnn
    from derl_rnn.config import PPOConfig

    flags = " ".join(TINY) + " --policy gru --units 8 --total-steps 128"
    assert train(tmp_path, "cli", flags) == 0
    cfg = PPOConfig(
        env="CartPole-v1",
        num_envs=2,
        steps_per_env=32,
        epochs=2,
        minibatches=2,
        policy="gru",
        units=8,
        total_steps=128,
        logdir=str(tmp_path),
        run_name="py",
    )
    assert derl_rnn.train(cfg) == str(tmp_path / "py")
    assert without_wall_clock(rows(tmp_path / "py")) == without_wall_clock(rows(tmp_path / "cli"))
    assert run_folder.read_config(str(tmp_path / "py")) == cfg
