"""The command line: defaults, boolean flags, one-line errors with exit status 2 and nothing on disk."""

import json
import os
import subprocess
import sys

import pytest

from derl_rnn.cli import config_fields, parse_config, to_argv
from derl_rnn.config import CONFIG_FORMAT, PPOConfig, ReinforceConfig, from_dict
from derl_rnn.run import main


def parse(argv):
    return parse_config(argv)[:2]


def test_boolean_flags_parse_false_as_false():
    cfg, given = parse(["--norm-obs", "false", "--anneal-lr", "0"])
    assert cfg.norm_obs is False and cfg.anneal_lr is False
    assert given == {"norm_obs", "anneal_lr"}
    assert parse(["--norm-obs", "True"])[0].norm_obs is True


def test_ode_cells_get_their_own_ppo_defaults_unless_given():
    cfg = parse(["--policy", "ltc"])[0]
    assert (cfg.units, cfg.lr) == (16, 5e-4)
    cfg = parse(["--policy", "ctrnn"])[0]
    assert (cfg.units, cfg.lr) == (16, 1e-3)
    cfg = parse(["--policy", "ltc", "--lr", "0.0002", "--units", "5"])[0]
    assert (cfg.units, cfg.lr) == (5, 2e-4)
    assert (parse(["--policy", "gru"])[0].units, parse(["--policy", "gru"])[0].lr) == (64, 3e-4)


def test_ltc_is_the_centred_ltc_with_a_gru_critic():
    """PPO's "ltc" has a GRU critic unless told; the other kinds a critic of their own kind, REINFORCE
    none."""
    assert PPOConfig(policy="ltc").actor_critic == ("ltc", "gru")
    assert parse(["--policy", "ltc", "--critic", "same"])[0].actor_critic == ("ltc", "ltc")
    assert PPOConfig(policy="ltc_report").actor_critic == ("ltc_report", "ltc_report")
    assert ReinforceConfig(policy="ltc").critic == "none"


@pytest.mark.parametrize("fmt", [1, 2, 5, "4"])
def test_a_config_of_another_format_is_refused_naming_both(fmt):
    """Only CONFIG_FORMAT and format 3 are read: in formats 1 and 2 "ltc" and --solver auto meant
    other cells and solvers, so nothing else loads, whatever it holds."""
    refused = rf"^config\.json is config format {fmt!r}; this derl_rnn reads formats 3 and 4 only"
    with pytest.raises(ValueError, match=refused):
        from_dict({"format": fmt, "policy": "gru"}, source="config.json")
    assert from_dict({"format": CONFIG_FORMAT, "policy": "ltc"}).ode == PPOConfig().ode


@pytest.mark.parametrize(
    "backend, vec_env",
    [
        ({}, "auto"),
        ({"mujoco_batch": "false"}, "serial"),
        ({"mujoco_batch": "true"}, "mujoco"),
        ({"asynchronous": True}, "async"),
        ({"env_workers": 4}, "async"),  # its worker processes went; async steps the same numbers
        ({"envpool": True, "mujoco_batch": "false"}, "envpool"),
    ],
)
def test_a_format_3_config_reads_its_backend_flags_as_the_vec_env_that_replaced_them(backend, vec_env):
    saved = {**PPOConfig(policy="gru", seed=7).to_dict(), "format": 3, **backend}
    del saved["vec_env"]
    assert from_dict(saved) == PPOConfig(policy="gru", seed=7, vec_env=vec_env)


def test_a_run_folder_of_another_config_format_is_refused_in_one_line(tmp_path, capsys):
    """A config.json without a format field (format 1) as the --resume of the command line: one line
    naming the file, what it holds and what this version reads, exit 2; nothing written."""
    values = {k: v for k, v in PPOConfig().to_dict().items() if k != "format"}
    (tmp_path / "config.json").write_text(json.dumps(values))
    with pytest.raises(SystemExit) as stop:
        parse_config(["--resume", str(tmp_path)])
    assert stop.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()[-1:]
    assert f"{tmp_path / 'config.json'} is config format 1; this derl_rnn reads formats 3 and 4 only" in line
    assert os.listdir(tmp_path) == ["config.json"]


def test_a_resume_may_move_its_envs_between_backends_but_not_to_or_from_envpool(tmp_path, capsys):
    """Every backend but envpool gives the same steps; EnvPool draws other episodes for a seed."""
    for saved, given, allowed in (("serial", "async", True), ("auto", "mujoco", True), ("serial", "envpool", False)):
        (tmp_path / "config.json").write_text(json.dumps(PPOConfig(vec_env=saved).to_dict()))
        if allowed:
            assert parse_config(["--resume", str(tmp_path), "--vec-env", given])[0].vec_env == given
            continue
        with pytest.raises(SystemExit) as stop:
            parse_config(["--resume", str(tmp_path), "--vec-env", given])
        assert stop.value.code == 2
        assert "--vec-env envpool cannot change when resuming a run that steps with serial" in capsys.readouterr().err


def test_the_python_config_equals_the_command_lines():
    assert PPOConfig(policy="ltc") == parse(["--policy", "ltc"])[0]
    assert PPOConfig(policy="ltc").ode.solver == "auto"
    cfg = parse(["--policy", "ltc", "--cell-dt", "0.5", "--lr", "0.002", "--norm-obs", "false", "--seed", "3"])[0]
    assert cfg.ode.dt == 0.5
    assert parse(to_argv(cfg))[0] == cfg  # the launcher's round trip
    assert from_dict(cfg.to_dict()) == cfg  # config.json's


def test_a_flat_config_json_still_loads():
    """The flat form: ODE options beside the other fields, a --resume entry, fields missing."""
    old = {
        "alg": "ppo",
        "policy": "ltc",
        "units": 5,
        "solver": "euler",
        "cell_dt": 0.5,
        "resume": "",
        "lr": 2e-4,
    }
    cfg = from_dict(old)
    assert (cfg.units, cfg.ode.solver, cfg.ode.dt, cfg.ode.unfolds, cfg.epochs) == (5, "euler", 0.5, None, 10)
    with pytest.raises(ValueError, match="unknown setting 'bogus'"):
        from_dict({**old, "bogus": 1})


def test_auto_steps_the_mujoco_batch_where_it_is_faster_and_serial_elsewhere():
    """auto: the two cart-poles from MUJOCO_BATCH_FROM envs; another value is one of the choices."""
    from derl_rnn.config import MUJOCO_BATCH_ENVS, MUJOCO_BATCH_FROM
    from derl_rnn.envs.backends.mujoco_batch import TASKS

    assert tuple(TASKS) == MUJOCO_BATCH_ENVS
    n = MUJOCO_BATCH_FROM
    assert PPOConfig().vec_env == "auto" and PPOConfig(num_envs=n).vec_backend == "mujoco"
    assert PPOConfig(env="InvertedDoublePendulum-v5", num_envs=n).vec_backend == "mujoco"
    assert parse(["--vec-env", "mujoco", "--num-envs", "1"])[0].vec_backend == "mujoco"
    for off in (["--num-envs", str(n - 1)], ["--env", "CartPole-v1"], ["--obs-extras", "true"]):
        assert parse(["--num-envs", str(n), *off])[0].vec_backend == "serial", off
    assert parse(["--num-envs", str(n), "--vec-env", "async"])[0].vec_backend == "async"
    with pytest.raises(ValueError, match="--vec-env 'workers' is unknown; choose from auto, serial, async, envpool, "):
        from_dict({"alg": "ppo", "vec_env": "workers"})


def test_each_algorithm_has_its_own_defaults():
    assert parse([])[0].env == "InvertedPendulum-v5"
    cfg = parse(["--alg", "reinforce"])[0]
    assert isinstance(cfg, ReinforceConfig)
    assert (cfg.env, cfg.seq_len, cfg.lr, cfg.clip_norm) == ("Acrobot-v1", 10, 0.01, 5.0)


def test_every_field_has_help_text():
    for cls in (PPOConfig, ReinforceConfig):
        for field, _ in config_fields(cls):
            assert len(field.metadata["help"]) > 10, field.name


def test_exit_status_of_the_real_command(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "derl_rnn.run", "--policy", "nope", "--logdir", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("python -m derl_rnn.run: error: --policy 'nope'")
    assert os.listdir(tmp_path) == []


def test_help_lists_every_flag_with_its_default(capsys):
    with pytest.raises(SystemExit):
        main(["--alg", "reinforce", "--help"])
    text = capsys.readouterr().out
    for field, _ in config_fields(ReinforceConfig):
        assert (field.metadata.get("flag") or field.name.replace("_", "-")) in text
    assert "Acrobot-v1" in text and "(default: 0.01)" in text
    assert "semi_implicit" in " ".join(text.split())  # the choices are listed


@pytest.mark.slow
def test_config_json_and_tensorboard_curves_are_written(tmp_path):
    assert (
        main(
            [
                "--env",
                "CartPole-v1",
                "--num-envs",
                "2",
                "--steps-per-env",
                "16",
                "--total-steps",
                "32",
                "--epochs",
                "1",
                "--minibatches",
                "1",
                "--logdir",
                str(tmp_path),
                "--run-name",
                "r",
            ]
        )
        == 0
    )
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    assert cfg["env"] == "CartPole-v1" and cfg["units"] == 64 and cfg["alg"] == "ppo"
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "r" / "tb")).Reload()
    tags = set(events.Tags()["tensors"]) | set(events.Tags()["scalars"])
    assert {"episode_return", "policy_loss", "approx_kl", "clip_frac", "explained_variance", "lr"} <= tags
    steps = [e.step for e in (events.Tensors("policy_loss") or events.Scalars("policy_loss"))]
    assert steps == [32]  # x-axis: env steps


def test_a_preset_sets_defaults_that_flags_still_override():
    from derl_rnn.config import with_preset

    cfg = parse(["--preset", "cartpole-report", "--policy", "ltc", "--units", "5"])[0]
    assert (cfg.preset, cfg.reward, cfg.lr, cfg.vf_coef, cfg.units) == (
        "cartpole-report",
        "cartpole-report",
        2e-4,
        0.25,
        5,
    )
    assert cfg == with_preset("cartpole-report", policy="ltc", units=5)
    assert parse(to_argv(cfg))[0] == cfg  # the launcher passes the preset on
    assert parse(["--preset", "cartpole-report", "--lr", "0.001"])[0].lr == 1e-3


QUIET_VARS = ("TF_CPP_MIN_LOG_LEVEL",)  # what the suite's own quiet import set


@pytest.mark.slow
def test_a_first_run_reads_clean(tmp_path):
    """No TensorFlow C++ lines (oneDNN, absl, a CUDA probe on a CPU machine) unless asked for, from
    the command line or from Python."""
    flags = "--env CartPole-v1 --num-envs 2 --steps-per-env 16 --total-steps 32 --epochs 1 --minibatches 1"
    cmd = [sys.executable, "-m", "derl_rnn.run", *flags.split(), "--logdir", str(tmp_path)]
    env = {k: v for k, v in os.environ.items() if k not in QUIET_VARS}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert out.returncode == 0
    lines = out.stderr.strip().splitlines()
    assert lines[0].startswith("run folder: ") and lines[-1].startswith("done: 32 steps in ")
    assert all(line.startswith("[ppo mlp CartPole-v1]") for line in lines[1:-1])
    python = (
        "import derl_rnn; from derl_rnn.config import PPOConfig; derl_rnn.train(PPOConfig(env='CartPole-v1', "
        f"num_envs=2, steps_per_env=16, total_steps=32, epochs=1, minibatches=1, logdir={str(tmp_path)!r}))"
    )
    out = subprocess.run([sys.executable, "-c", python], capture_output=True, text=True, env=env)
    assert out.returncode == 0
    lines = out.stderr.strip().splitlines()
    assert lines[0].startswith("run folder: ") and all(line.startswith("[ppo mlp CartPole-v1]") for line in lines[1:])


# TensorFlow's import, its devices' probe (a failed CUDA call on a machine without a GPU) and a compile
FIRST_OPS = (
    "from derl_rnn.system.quiet import import_tensorflow; import_tensorflow(); import tensorflow as tf; "
    "tf.function(lambda x: 2 * x, jit_compile=True)(tf.ones(3))"
)


@pytest.mark.slow
def test_tensorflow_speaks_when_asked_to():
    env = {**{k: v for k, v in os.environ.items() if k not in QUIET_VARS}, "TF_CPP_MIN_LOG_LEVEL": "0"}
    loud = subprocess.run([sys.executable, "-c", FIRST_OPS], capture_output=True, text=True, env=env)
    assert loud.returncode == 0 and loud.stderr.strip()  # TensorFlow's own start-up lines


@pytest.mark.slow
@pytest.mark.parametrize("level", ["1", "2", "3"])
def test_a_log_level_the_user_set_keeps_the_start_up_quiet(level):
    env = {**{k: v for k, v in os.environ.items() if k not in QUIET_VARS}, "TF_CPP_MIN_LOG_LEVEL": level}
    out = subprocess.run([sys.executable, "-c", FIRST_OPS], capture_output=True, text=True, env=env)
    assert out.returncode == 0 and out.stderr == ""


# Each command's --help, and the packages a study script or an env worker imports, must not wait
# for TensorFlow (seconds) or print its start-up lines.
NO_TENSORFLOW = """
import contextlib, io, runpy, sys
for module in ("derl_rnn.studies.runs", "derl_rnn.studies.launcher", "derl_rnn.studies.experiment",
               "derl_rnn.studies.search", "derl_rnn.envs.pipeline", "derl_rnn.envs.backends.subprocess",
               "derl_rnn.run_files.run_folder", "derl_rnn.system.stop_signals", "derl_rnn.analysis.curves",
               "derl_rnn.analysis.stats", "derl_rnn.analysis.failures"):
    __import__(module)
for command in ("run", "evaluate", "export", "tune"):
    sys.argv = [command, "--help"]
    with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
        runpy.run_module("derl_rnn." + command, run_name="__main__")
    assert "usage:" in out.getvalue(), command
print(sorted(m for m in sys.modules if m.split(".")[0] in ("tensorflow", "keras")))
"""


def test_help_and_the_studies_load_no_tensorflow():
    out = subprocess.run([sys.executable, "-c", NO_TENSORFLOW], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
