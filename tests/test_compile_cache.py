"""XLA's persistent compilation cache: a second process loads what the first compiled, same numbers."""

import os
import subprocess
import sys

import pytest

from derl_rnn.run_files.logger import WALL_CLOCK, read_rows
from derl_rnn.system.compile_cache import FLAG, with_cache
from tests.conftest import without_cache_flag


def test_with_cache_adds_the_flag_once():
    env = with_cache({"TF_XLA_FLAGS": "--tf_xla_auto_jit=0"}, "/tmp/c")
    assert env["TF_XLA_FLAGS"] == f"--tf_xla_auto_jit=0 {FLAG}=/tmp/c"
    assert with_cache(env, "/elsewhere") == env  # one the user set wins


@pytest.mark.slow
def test_a_warm_cache_gives_the_same_run(tmp_path):
    flags = "--env CartPole-v1 --policy gru --units 8 --num-envs 2 --steps-per-env 32 --total-steps 64"
    flags += " --epochs 2 --minibatches 2"
    env = with_cache({**os.environ, "TF_XLA_FLAGS": without_cache_flag()}, str(tmp_path / "cache"))
    curves = []
    for name in ("cold", "warm"):
        cmd = [sys.executable, "-m", "derl_rnn.run", *flags.split(), "--logdir", str(tmp_path), "--run-name", name]
        subprocess.run(cmd, env=env, check=True, capture_output=True)
        if name == "cold":
            entries = os.listdir(tmp_path / "cache")
            assert any(e.startswith("xla_compile_cache") for e in entries), entries
        rows = read_rows(str(tmp_path / name / "progress.csv"))
        curves.append([{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rows])
    assert curves[0] == curves[1]
