"""The launcher's Ray backend on a two-node Ray cluster on this machine (one CPU each), with the
--tiny Acrobot experiment: two trials at once land on the two nodes; the experiment on Ray resumes
its run killed mid-run, and relaunched it skips it. (A folder killed before its first checkpoint
restarts through the same ``runs.plan`` on both backends: test_sweep.py.) Skipped without Ray."""

import os
import re
import secrets
import socket
import subprocess
import sys

import pytest

from derl_rnn.config import ReinforceConfig
from derl_rnn.run_files import run_folder
from derl_rnn.studies.launcher import launch
from derl_rnn.studies.runs import RunSpec
from derl_rnn.system.files import KILL_POINT
from tests.helpers import requires_extra

requires_extra("ray", "ray.tune")
if not os.environ.get("DERL_RNN_CLUSTER_TESTS"):  # #10: the cluster tests may have a run of their own
    pytest.skip(
        "starts a two-node Ray cluster (about 80 s): DERL_RNN_CLUSTER_TESTS=1 runs it, as .ci/run does",
        allow_module_level=True,
    )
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


def acrobot(seed: int, total: int, save_every: int) -> RunSpec:
    """A run as acrobot_gru_reinforce.py --tiny makes it (its gru-s0 with 1000 steps: about two updates)."""
    config = ReinforceConfig(
        env="Acrobot-v1", units=16, seq_len=10, total_steps=total, seed=seed, save_every=save_every
    )
    return RunSpec(f"gru-s{seed}", config)


def test_ray_kill_resume_skip_and_two_nodes_then_the_experiment_resumes_on_ray(cluster, tmp_path, capsys):
    root = str(tmp_path)
    # two runs at once: gru-s0 (a checkpoint every update) dies writing its second, mid-run;
    # gru-s1 (one update, one checkpoint) finishes
    specs = [acrobot(0, 1000, save_every=1), acrobot(1, 500, save_every=10)]
    killed = launch(specs, root, backend="ray", address=cluster, env={KILL_POINT: "checkpoint.npz:2"})
    assert killed == {"gru-s0": -9, "gru-s1": 0}
    assert 0 < run_folder.saved_step(os.path.join(root, "gru-s0")) < 1000
    nodes = []
    for spec in specs:
        with open(os.path.join(root, spec.name + ".log")) as f:
            nodes.append(re.findall(r"# on Ray node (\w+)", f.read())[0])
    assert len(set(nodes)) == 2  # one trial per node
    # the experiment's sweep is gru-s0 at --tiny: on Ray it resumes it, then relaunched skips it
    import experiments.acrobot_gru_reinforce as experiment

    flags = ["--tiny", "--root", root, "--backend", "ray", "--address", cluster]
    capsys.readouterr()
    assert experiment.main(flags) == 0
    assert "gru-s0: resumed, exit 0" in capsys.readouterr().out
    assert run_folder.saved_step(os.path.join(root, "gru-s0")) == 1000
    assert experiment.main(flags) == 0
    assert "gru-s0: finished, skipped" in capsys.readouterr().out
    assert os.path.getsize(os.path.join(root, "episode_length.png")) > 0
