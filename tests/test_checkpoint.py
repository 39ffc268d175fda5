"""Checkpoints keyed by variable path: stable across processes and build orders; files of another format
are refused; the env's spaces in the run folder, read back equal."""

import json
import os
import re

import gymnasium as gym
import numpy as np
import pytest

from derl_rnn.analysis.frozen_policy import load_policy
from derl_rnn.cells.registry import policy_kinds
from derl_rnn.config import CONFIG_FORMAT
from derl_rnn.run_files import checkpoint, run_folder
from tests.helpers import saved_run, trainer

TINY = ["--env", "CartPole-v1", "--num-envs", "2", "--units", "4"]

QUICK_KINDS = ("mlp", "gru", "lstm", "cfc", "lmu", "ltc")


def randomise(variables, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for v in variables:
        v.assign(rng.normal(size=v.shape).astype(np.float32))


# the quick loop builds one ODE cell: the others' builds take seconds each
@pytest.mark.parametrize(
    "kind", [k if k in QUICK_KINDS else pytest.param(k, marks=pytest.mark.slow) for k in policy_kinds()]
)
def test_variable_paths_are_unique_and_the_same_in_every_build(kind):
    """No per-process counters: a second policy of the same kind (in the same process, where Keras
    would number unnamed layers lstm_cell_1, ...) has the same paths."""
    first, second = (trainer(*TINY, "--policy", kind) for _ in range(2))
    for t in (first, second):
        checkpoint.named(t.policy.weights, "policy")  # raises on a duplicate path
        checkpoint.named(t.alg.optimizer.variables, "optimizer")
    assert [v.path for v in first.policy.weights] == [v.path for v in second.policy.weights]
    assert [v.path for v in first.alg.optimizer.variables] == [v.path for v in second.alg.optimizer.variables]


def test_a_checkpoint_loads_by_name_whatever_order_the_layers_were_built_in(tmp_path):
    source = trainer(*TINY, "--policy", "gru", run_dir=str(tmp_path))
    randomise(source.policy.weights, 0)
    os.makedirs(tmp_path, exist_ok=True)
    source.save()
    target = trainer(*TINY, "--policy", "gru")
    layers = target.policy._layers  # swapped: what creating the critic before the actor does
    i, j = (next(k for k, layer in enumerate(layers) if layer.name == name) for name in ("actor", "critic"))
    layers[i], layers[j] = layers[j], layers[i]
    assert [v.path for v in target.policy.weights] != [v.path for v in source.policy.weights]
    # by position, the critic's GRU kernel would land in the actor's, silently: same shapes
    pairs = zip(source.policy.weights, target.policy.weights)
    assert any(a.path != b.path and a.shape == b.shape for a, b in pairs)
    checkpoint.load(str(tmp_path / "checkpoint.npz"), target.policy)
    source_by_path = {v.path: v.numpy() for v in source.policy.weights}
    for v in target.policy.weights:
        np.testing.assert_array_equal(v.numpy(), source_by_path[v.path])


def saved_arrays(folder, kind: str) -> dict[str, np.ndarray]:
    """The arrays of a fresh ``kind`` policy's checkpoint written into ``folder``."""
    t = trainer(*TINY, "--policy", kind, run_dir=str(folder))
    os.makedirs(folder, exist_ok=True)
    t.save()
    with np.load(folder / "checkpoint.npz") as f:
        return {k: f[k] for k in f.files}


def test_a_checkpoint_of_another_structure_fails_naming_the_array(tmp_path):
    data = saved_arrays(tmp_path, "gru")
    data["policy/actor_cell/kernel_renamed"] = data.pop("policy/actor_cell/kernel")
    np.savez(tmp_path / "checkpoint.npz", **data)
    target = trainer(*TINY, "--policy", "gru")
    before = [v.numpy() for v in target.policy.weights]
    with pytest.raises(ValueError, match="does not fit this policy: it holds no policy array 'actor_cell/kernel'"):
        checkpoint.load(str(tmp_path / "checkpoint.npz"), target.policy)
    assert all(np.array_equal(a, v.numpy()) for a, v in zip(before, target.policy.weights))  # nothing assigned


@pytest.mark.parametrize("held", [1, checkpoint.FORMAT + 1])
def test_a_checkpoint_of_another_format_is_refused_naming_both(tmp_path, held):
    """Format 1 (no "format" entry) keyed the arrays by position, which only the build order of its
    day matched; a file of format 1 or a newer one is refused before anything is assigned."""
    data = {k: v for k, v in saved_arrays(tmp_path, "mlp").items() if k != "format"}
    np.savez(tmp_path / "checkpoint.npz", **data, **({} if held == 1 else {"format": np.array(held)}))
    target = trainer(*TINY, "--policy", "mlp")
    before = [v.numpy() for v in target.policy.weights]
    message = f"checkpoint.npz is checkpoint format {held}; this derl_rnn reads format {checkpoint.FORMAT} only"
    with pytest.raises(ValueError, match=message):
        checkpoint.load(str(tmp_path / "checkpoint.npz"), target.policy)
    with pytest.raises(ValueError, match=message):
        checkpoint.read_info(str(tmp_path / "checkpoint.npz"))
    assert all(np.array_equal(a, v.numpy()) for a, v in zip(before, target.policy.weights))


@pytest.mark.parametrize("edit", ["config", "checkpoint"])
def test_a_run_folder_of_another_format_does_not_load(tmp_path, edit):
    """``load_policy`` (evaluate, export) on a run folder whose config.json has no format field or
    whose checkpoint.npz has none: the ValueError names the file and both formats."""
    folder = tmp_path / "run"
    source = trainer(*TINY, "--policy", "ltc", run_dir=str(folder))
    os.makedirs(folder)
    run_folder.write_config(source.cfg, str(folder))
    run_folder.write_spaces(str(folder), source.envs.single_observation_space, source.envs.single_action_space)
    source.save()
    if edit == "config":
        values = json.loads((folder / run_folder.CONFIG).read_text())
        assert values.pop("format") == CONFIG_FORMAT
        (folder / run_folder.CONFIG).write_text(json.dumps(values))
        message = f"{folder / run_folder.CONFIG} is config format 1; this derl_rnn reads formats 3 and {CONFIG_FORMAT}"
    else:
        with np.load(folder / run_folder.CHECKPOINT) as f:
            data = {k: f[k] for k in f.files if k != "format"}
        np.savez(folder / run_folder.CHECKPOINT, **data)
        message = f"{folder / run_folder.CHECKPOINT} is checkpoint format 1; this derl_rnn reads format 2 only"
    with pytest.raises(ValueError, match=re.escape(message)):
        load_policy(str(folder))


@pytest.mark.slow
def test_kept_checkpoints_are_evaluated_by_step(tmp_path, capsys):
    from derl_rnn.evaluate import main as evaluate
    from derl_rnn.run import main

    flags = [*TINY, "--policy", "gru", "--steps-per-env", "32", "--epochs", "1", "--minibatches", "1"]
    flags += ["--total-steps", "256", "--keep-checkpoints", "100", "--logdir", str(tmp_path), "--run-name", "r"]
    assert main(flags) == 0
    run_dir = str(tmp_path / "r")
    last = capsys.readouterr().err.strip().splitlines()[-1]  # where the run is and what to type next
    assert last.startswith(f"done: 256 steps in {run_dir}; next: python -m derl_rnn.evaluate {run_dir} | ")
    assert last.endswith(f"python -m derl_rnn.run --resume {run_dir} --total-steps 512")
    assert run_folder.kept_steps(run_dir) == [128, 256]  # updates of 64 steps: the first ones past 100 and 200
    early, latest = (load_policy(run_dir, step)[0] for step in (128, None))
    assert any(not np.array_equal(a.numpy(), b.numpy()) for a, b in zip(early.weights, latest.weights))
    assert run_folder.saved_step(run_dir) == 256
    capsys.readouterr()
    assert evaluate([run_dir, "--step", "128", "--runs", "1", "--steps", "16"]) == 0
    assert "at step 128" in capsys.readouterr().out
    assert evaluate([run_dir, "--step", "64", "--runs", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("has no checkpoint kept at step 64; kept: 128, 256") and len(err.splitlines()) == 1


# every kind a run's spaces.json holds, with bounds that are not one number, a start, and dtypes
# other than the defaults; the Dict's keys out of sorted order
SPACES = gym.spaces.Dict(
    [
        ("pos", gym.spaces.Box(-np.inf, np.inf, (3,), np.float64)),
        ("bounded", gym.spaces.Box(np.float32([-1.5, 0.1]), np.float32([2.0, np.finfo(np.float32).max]))),
        ("frame", gym.spaces.Box(0, 255, (4, 7, 7), np.uint8)),
        ("ints", gym.spaces.Box(np.array([[-3, 0]]), np.array([[5, 9]]), (1, 2), np.int16)),
        ("cue", gym.spaces.Discrete(3, start=-1, dtype=np.int32)),
        ("grid", gym.spaces.MultiDiscrete([[2, 3], [4, 5]], start=[[1, 0], [0, -2]])),
        ("bits", gym.spaces.MultiBinary(4)),
        ("plane", gym.spaces.MultiBinary([2, 3])),
        ("pair", gym.spaces.Tuple([gym.spaces.Discrete(2), gym.spaces.Dict({"b": gym.spaces.MultiBinary(1)})])),
    ]
)


def assert_same_space(read: gym.Space, written: gym.Space) -> None:
    """Equal as gymnasium compares them, and also in what its ``==`` lets pass: exact bounds, the
    bounds' dtype and the order of a Dict's keys."""
    assert type(read) is type(written) and read == written and read.dtype == written.dtype
    if isinstance(written, gym.spaces.Box):
        for a, b in [(read.low, written.low), (read.high, written.high)]:
            assert a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(written, gym.spaces.Dict):
        assert list(read.spaces) == list(written.spaces)
    if isinstance(written, (gym.spaces.Dict, gym.spaces.Tuple)):
        for r, w in zip(subspaces(read), subspaces(written), strict=True):
            assert_same_space(r, w)


def subspaces(space: gym.Space) -> list[gym.Space]:
    return list(space.spaces.values() if isinstance(space, gym.spaces.Dict) else space.spaces)


@pytest.mark.parametrize("key", [*SPACES.spaces, "all"])
def test_every_space_kind_is_read_back_from_the_run_folder_as_written(tmp_path, key):
    observation = SPACES if key == "all" else SPACES[key]
    action = gym.spaces.Box(-2, np.array([1, 3], np.float32))
    run_folder.write_spaces(str(tmp_path), observation, action)
    read = run_folder.read_spaces(str(tmp_path))
    assert_same_space(read[0], observation)
    assert_same_space(read[1], action)


def test_a_space_no_run_holds_is_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="a Text space cannot be written; a run's spaces hold Box, Discrete"):
        run_folder.write_spaces(str(tmp_path), gym.spaces.Text(5), gym.spaces.Discrete(2))
    (tmp_path / run_folder.SPACES).write_text(json.dumps({"observation": {"type": "Box"}}))
    message = f"{tmp_path / run_folder.SPACES} cannot be read as a run's spaces (KeyError: "
    with pytest.raises(ValueError, match=re.escape(message)):
        run_folder.read_spaces(str(tmp_path))


def test_a_folder_without_its_spaces_is_refused_in_one_line(tmp_path):
    """The policy is built from the spaces the run wrote when it started, never from its env."""
    run_dir = saved_run(tmp_path / "r", *TINY, "--policy", "gru")
    os.remove(os.path.join(run_dir, run_folder.SPACES))
    with pytest.raises(ValueError) as refused:
        load_policy(run_dir)
    line = str(refused.value)
    assert line.startswith(f"{run_dir!r} has no spaces.json (every start of a run writes it"), line
    assert len(line.splitlines()) == 1


def test_evaluate_refuses_an_env_that_changed_since_the_run_in_one_line(tmp_path, capsys, monkeypatch):
    """The policy is built from the saved spaces, so the env's change shows only when the env is made."""
    from derl_rnn.evaluate import main as evaluate
    from tests import toy_envs

    run_dir = saved_run(tmp_path / "r", "--env", "tests.toy_envs:Growing-v0", "--policy", "gru", "--units", "4")
    monkeypatch.setattr(toy_envs.Growing, "extra", 1)
    assert evaluate([run_dir, "--runs", "1", "--steps", "4"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "'tests.toy_envs:Growing-v0' now gives the spaces Box(-inf, inf, (3,), float32) and Discrete(2)" in line
