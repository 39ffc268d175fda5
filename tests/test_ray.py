"""The launcher's Ray backend on a two-node Ray cluster on this machine (one CPU each): the Acrobot
experiment trains through it and a relaunch skips; a run killed mid-run resumes; two trials at once
land on the two nodes. (A folder killed before its first checkpoint restarts through the same
``launcher.plan`` on both backends: test_sweep.py.) Skipped without Ray."""

import os
import re
import secrets
import socket
import subprocess
import sys

import pytest

from derl_rnn import checkpoint
from derl_rnn.config import ReinforceConfig
from derl_rnn.files import KILL_POINT
from derl_rnn.studies.launcher import RunSpec, launch

pytest.importorskip("ray.tune")
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RAY = os.path.join(os.path.dirname(sys.executable), "ray")


@pytest.fixture(scope="module")
def cluster():
    """A head and a worker node, each of one CPU, with a token of their own -> the head's address.
    ``ray stop --force`` ends every Ray process of the nodes (and of the trials) afterwards."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"127.0.0.1:{port}"
    with pytest.MonkeyPatch.context() as env:
        env.setenv("RAY_AUTH_TOKEN", secrets.token_hex(16))  # Ray >= 2.52 may require one; the driver too
        env.setenv("PYTHONPATH", os.pathsep.join(p for p in (REPO, os.environ.get("PYTHONPATH")) if p))
        common = ["--num-cpus", "1", "--disable-usage-stats"]
        try:
            head = ["--head", "--port", str(port), "--include-dashboard", "false"]
            subprocess.run([RAY, "start", *head, *common], check=True, capture_output=True)
            subprocess.run([RAY, "start", "--address", address, *common], check=True, capture_output=True)
            yield address
        finally:
            subprocess.run([RAY, "stop", "--force"], capture_output=True)


def acrobot(seed: int, save_every: int) -> RunSpec:
    """A run as acrobot_gru_reinforce.py --tiny makes it (1000 steps, about two updates)."""
    config = ReinforceConfig(env="Acrobot-v1", units=16, seq_len=10, total_steps=1000, seed=seed, save_every=save_every)
    return RunSpec(f"gru-s{seed}", config)


def test_ray_experiment_skips_resumes_and_spreads_over_nodes(cluster, tmp_path, capsys):
    import experiments.acrobot_gru_reinforce as experiment

    root = str(tmp_path)
    flags = ["--tiny", "--root", root, "--backend", "ray", "--address", cluster]
    assert experiment.main(flags) == 0
    assert "gru-s0: trained, exit 0" in capsys.readouterr().out
    assert checkpoint.read_info(os.path.join(root, "gru-s0"))["step"] == 1000

    # two runs at once: gru-s1 (a checkpoint every update) dies writing its second, mid-run;
    # gru-s2 (one checkpoint, at the end) finishes
    specs = [acrobot(1, save_every=1), acrobot(2, save_every=10)]
    killed = launch(specs, root, backend="ray", address=cluster, env={KILL_POINT: "checkpoint.npz:2"})
    assert killed == {"gru-s1": -9, "gru-s2": 0}
    assert 0 < checkpoint.read_info(os.path.join(root, "gru-s1"))["step"] < 1000
    assert launch(specs, root, backend="ray", address=cluster) == {"gru-s1": 0, "gru-s2": 0}
    out = capsys.readouterr().out
    assert "gru-s1: resumed, exit 0" in out and "gru-s2: finished, skipped" in out
    assert checkpoint.read_info(os.path.join(root, "gru-s1"))["step"] == 1000
    nodes = []
    for spec in specs:  # where each ran first: one trial per node
        with open(os.path.join(root, spec.name + ".log")) as f:
            nodes.append(re.findall(r"# on Ray node (\w+)", f.read())[0])
    assert len(set(nodes)) == 2
    assert experiment.main(flags) == 0
    assert "gru-s0: finished, skipped" in capsys.readouterr().out
