"""Every observation and action space kind: each trains on a task whose reward needs that part read
correctly (``tests/space_envs.py``), its checkpoint and its export act as the trainer's policy, the
async backend gives the in-process rollout, and what no policy can take is
refused with one line before anything is written."""

import importlib.util
import os

import gymnasium as gym
import numpy as np
import pytest
import tensorflow as tf

import tests.space_envs  # noqa: F401  (registers the envs)
from derl_rnn.analysis.agent import Agent
from derl_rnn.analysis.frozen_policy import FrozenPolicy
from derl_rnn.data.spaces import obs_parts
from derl_rnn.envs.make import make_env
from derl_rnn.envs.normalizers import ObsNormalizer
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.export import ONNX_OPSET, env_obs_spec, exported_module, signatures
from derl_rnn.nets.obs_encoder import ObsEncoder
from derl_rnn.trainer import Trainer
from tests.helpers import config

ENV = "tests.space_envs:"
QUICK = ["--num-envs", "8", "--steps-per-env", "64", "--gamma", "0", "--norm-reward", "false"]
# kind -> (flags, steps): each reaches a greedy score >= 0.9 where chance (or a wrong encoding) cannot
TASKS = {
    "discrete": (["--env", ENV + "DiscreteEcho-v0"], 8192),
    "multidiscrete": (["--env", ENV + "MultiDiscreteMatch-v0"], 8192),
    "multibinary": (["--env", ENV + "MultiBinaryCopy-v0"], 8192),
    "image": (["--env", ENV + "ImageQuadrant-v0", "--epochs", "4", "--minibatches", "4"], 4096),
    "dict": (["--env", ENV + "CueAndSign-v0", "--drop-obs", "mission"], 16384),
    "tuple": (["--env", ENV + "CueAndSign-v0", "--env-kwargs", '{"as_tuple": true}', "--drop-obs", "2"], 16384),
    # the previous action and reward as parts: an MLP finds the episode's paying arm (best 0.875)
    "extras": (["--env", ENV + "HiddenArm-v0", "--obs-extras", "true", "--gamma", "0.9", "--lr", "3e-3"], 24576),
}
THRESHOLD = {"extras": 0.7}  # else 0.9


def greedy_score(agent: Agent, episodes: int = 25) -> float:
    """Mean reward per step of the deterministic policy (1 is perfect)."""
    env, total, steps = agent.make_env(), 0.0, 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=1000 + ep)
        agent.reset()
        done = False
        while not done:
            obs, reward, term, trunc, _ = env.step(agent.act(obs)[0])
            total, steps, done = total + reward, steps + 1, term or trunc
    return total / steps


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """kind -> a trained run folder (one training per kind, shared by the tests below)."""
    root, runs = tmp_path_factory.mktemp("spaces"), {}

    def get(kind):
        if kind not in runs:
            flags, steps = TASKS[kind]
            cfg = config(*QUICK, *flags, "--total-steps", str(steps), "--logdir", str(root), "--run-name", kind)
            Trainer(cfg, str(root / kind)).train()
            runs[kind] = str(root / kind)
        return runs[kind]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(TASKS))
def test_each_space_kind_learns_its_task(trained, kind):
    assert greedy_score(Agent.load(trained(kind))) >= THRESHOLD.get(kind, 0.9)


@pytest.mark.slow
def test_without_the_previous_action_and_reward_the_arm_is_a_guess(tmp_path):
    flags, steps = TASKS["extras"]
    cfg = config(*QUICK, *flags, "--obs-extras", "false", "--total-steps", str(steps), "--logdir", str(tmp_path))
    Trainer(cfg, str(tmp_path / "r")).train()
    assert greedy_score(Agent.load(str(tmp_path / "r"))) <= 0.45  # chance: 0.33


def test_obs_extras_are_the_previous_action_and_reward_and_none_at_a_start():
    env = make_env(EnvSpec("CartPole-v1", obs_extras=True))
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"obs", "prev_action", "prev_reward"} and obs["obs"].shape == (4,)
    assert obs["prev_action"] == 0 and obs["prev_reward"].tolist() == [0.0]
    obs = env.step(1)[0]
    assert obs["prev_action"] == 1 and obs["prev_reward"].tolist() == [1.0]
    box = make_env(EnvSpec("InvertedPendulum-v5", obs_extras=True, reward="cartpole-report"))
    first, _ = box.reset(seed=0)
    assert first["prev_action"].tolist() == [0.0]  # no action yet
    obs, reward, *_ = box.step(np.array([0.5], np.float32))
    assert obs["prev_action"].tolist() == [0.5] and obs["prev_reward"][0] == np.float32(reward)


@pytest.mark.slow
@pytest.mark.parametrize("env", ["MultiDiscreteMatch-v0", "MultiBinaryCopy-v0"])
def test_reinforce_sums_the_log_probs_of_independent_components(tmp_path, env):
    flags = ["--alg", "reinforce", "--env", ENV + env, "--policy", "gru", "--num-envs", "8", "--gamma", "0"]
    cfg = config(*flags, "--total-steps", "8192", "--logdir", str(tmp_path), "--run-name", "r")
    Trainer(cfg, str(tmp_path / "r")).train()
    assert greedy_score(Agent.load(str(tmp_path / "r"))) >= 0.9


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(TASKS))
def test_the_export_acts_as_the_checkpoint_for_each_kind(trained, kind, tmp_path):
    agent = Agent.load(trained(kind))
    env = agent.make_env()
    raw = [env.reset(seed=s)[0] for s in range(32)]
    want = []
    for obs in raw:
        agent.reset()
        want.append(agent.act(obs)[0])
    batch = {k: np.stack([o[k] for o in raw]) for k in raw[0]} if isinstance(raw[0], dict) else np.stack(raw)
    spec = env_obs_spec(agent.policy.parts, env.observation_space)
    module = exported_module(FrozenPolicy(agent.policy, agent.obs_norm, agent.spec), spec)
    tf.saved_model.save(module, str(tmp_path / "model"), signatures=signatures(module))
    loaded = tf.saved_model.load(str(tmp_path / "model"))
    state = loaded.initial_state(len(raw))
    got = loaded.step(batch, state)[0].numpy()
    np.testing.assert_array_equal(got.reshape(len(raw), -1), np.reshape(want, (len(raw), -1)))
    # the signature takes each part of a dict observation as an input of its own
    inputs = {f"obs_{k}": v for k, v in batch.items()} if isinstance(batch, dict) else {"obs": batch}
    by_signature = loaded.signatures["step"](**inputs, state=state)["action"].numpy()
    np.testing.assert_array_equal(by_signature, got)
    if kind in ("dict", "multidiscrete") and importlib.util.find_spec("tf2onnx"):
        import onnxruntime
        import tf2onnx

        step = signatures(module)["step"]
        path = str(tmp_path / "model.onnx")
        tf2onnx.convert.from_function(step, step.input_signature, opset=ONNX_OPSET, output_path=path)
        feed = {k: np.asarray(v, s.dtype.as_numpy_dtype) for (k, v), s in zip(inputs.items(), step.input_signature)}
        action = onnxruntime.InferenceSession(path).run(["action"], {**feed, "state": state.numpy()})[0]
        np.testing.assert_array_equal(action, got)


@pytest.mark.slow
def test_a_discrete_symbol_shown_a_step_ago_needs_memory(tmp_path):
    """Naming the symbol of the step before: the GRU learns it, the MLP stays near chance
    ((1 + 7 * 0.25) / 8 = 0.34: the first step of an episode pays whatever it names)."""
    scores = {}
    for policy in ("gru", "mlp"):
        flags = [*QUICK, "--env", ENV + "DiscreteEcho-v0", "--env-kwargs", '{"lag": 1}', "--policy", policy]
        flags += ["--seq-len", "8", "--total-steps", "24576", "--lr", "3e-3", "--logdir", str(tmp_path)]
        cfg = config(*flags, "--run-name", policy)
        Trainer(cfg, str(tmp_path / policy)).train()
        scores[policy] = greedy_score(Agent.load(str(tmp_path / policy)))
    assert scores["gru"] >= 0.9 and scores["mlp"] <= 0.5, scores


def test_parts_are_encoded_as_one_hots_scaled_pixels_and_flat_boxes():
    space = gym.spaces.Dict(
        {
            "d": gym.spaces.Discrete(3, start=-1),
            "m": gym.spaces.MultiDiscrete([2, 3], start=[1, 0]),
            "b": gym.spaces.MultiBinary(2),
            "x": gym.spaces.Box(-1, 1, (2, 2), np.float32),
        }
    )
    enc = ObsEncoder(obs_parts(space))
    obs = {
        "d": np.array([1, -1]),
        "m": np.array([[2, 0], [1, 2]]),
        "b": np.array([[1, 0], [0, 1]], np.int8),
        "x": np.arange(8, dtype=np.float32).reshape(2, 2, 2),
    }
    got = enc(obs).numpy()
    # parts in sorted key order: b, d, m, x
    want = np.array(
        [
            [1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1, 2, 3],
            [0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 4, 5, 6, 7],
        ],
        np.float32,
    )
    np.testing.assert_array_equal(got, want)
    assert enc.out_size == 14
    # sequences (B, L, ...) encode step by step
    seq = {k: np.stack([v, v], axis=1) for k, v in obs.items()}
    np.testing.assert_array_equal(enc(seq).numpy(), np.stack([want, want], axis=1))


def test_images_are_stored_as_uint8_and_only_float_boxes_are_normalised():
    t = Trainer(config(*QUICK, "--env", ENV + "ImageQuadrant-v0", "--total-steps", "512"), "/nonexistent")
    t.runner.reset(seed=0)
    ro = t.runner.collect(4)
    assert ro.obs.dtype == np.uint8 and ro.obs.shape == (4, 8, 8, 8, 3)
    assert ro.obs.max() > 200  # the raw pixels, not normalised ones
    space = make_env(EnvSpec(ENV + "CueAndSign-v0", drop_obs=("mission",))).observation_space
    norm = ObsNormalizer(obs_parts(space))
    obs = {"cue": np.array([2, 0]), "pos": np.full((2, 2, 2), 5.0)}
    out = norm(obs, update=True)
    assert out["cue"] is obs["cue"] and out["pos"].dtype == np.float32
    assert set(norm.state()) == {"pos.mean", "pos.var", "pos.count"}


@pytest.mark.slow
def test_async_envs_give_the_in_process_dict_rollout():
    flags = [*QUICK, "--env", ENV + "CueAndSign-v0", "--drop-obs", "mission", "--policy", "gru", "--num-envs", "4"]
    rollouts = []
    for vec_env in ("serial", "async"):
        t = Trainer(config(*flags, "--vec-env", vec_env, "--total-steps", "512"), "/nonexistent")
        t.runner.reset(seed=3)
        rollouts.append(t.runner.collect(20))
        t.envs.close()
    ours, theirs = rollouts
    for key in ("cue", "pos"):
        np.testing.assert_array_equal(ours.obs[key], theirs.obs[key])
    np.testing.assert_array_equal(ours.action, theirs.action)
    np.testing.assert_array_equal(ours.reward, theirs.reward)


@pytest.mark.parametrize(
    "flags, message",
    [
        (
            ["--env", ENV + "CueAndSign-v0"],
            "observation part 'mission' is a Text space, which no policy can encode; "
            "leave it out with --drop-obs mission",
        ),
        (["--env", ENV + "CueAndSign-v0", "--drop-obs", "mission,goal"], "--drop-obs 'goal' is not a part"),
        (["--env", ENV + "CueAndSign-v0", "--drop-obs", "mission", "--mask-obs", "1"], "--mask-obs hides entries"),
        (["--env", "CartPole-v1", "--drop-obs", "x"], "--drop-obs names parts of a Dict or Tuple observation"),
        (["--env", ENV + "DiscreteEcho-v0", "--env-kwargs", '{"size": 3}'], """'{"size": 3}' do not fit"""),
        (["--env", ENV + "DiscreteEcho-v0", "--env-kwargs", "[1]"], "is not a JSON object"),
        (["--env", ENV + "DiscreteEcho-v0", "--env-kwargs", "{x"], "is not JSON"),
    ],
)
def test_what_no_policy_can_take_is_refused_with_one_line_before_anything_is_written(tmp_path, capsys, flags, message):
    from derl_rnn.run import main

    argv = [*flags, "--logdir", str(tmp_path), "--run-name", "r", "--total-steps", "512"]
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not os.path.exists(tmp_path / "r")


def test_an_action_space_no_distribution_serves_is_refused_by_name():
    with pytest.raises(ValueError, match=r"action space Tuple.* is not supported; use a Discrete"):
        from derl_rnn.data.spaces import action_kind

        action_kind(gym.spaces.Tuple([gym.spaces.Discrete(2)]))


def test_env_kwargs_reach_the_env_and_config_json(tmp_path):
    cfg = config(*QUICK, "--env", ENV + "DiscreteEcho-v0", "--env-kwargs", '{"lag": 2}', "--total-steps", "512")
    assert cfg.env_kwargs == {"lag": 2}
    assert make_env(EnvSpec.of(cfg)).unwrapped.lag == 2
    from derl_rnn.cli import to_argv
    from derl_rnn.run_files.run_folder import read_config, write_config

    write_config(cfg, str(tmp_path))
    assert read_config(str(tmp_path)) == cfg
    assert config(*to_argv(cfg)) == cfg


@pytest.mark.slow
def test_a_dict_run_resumes_with_its_part_statistics(tmp_path):
    flags = [*QUICK, "--env", ENV + "CueAndSign-v0", "--drop-obs", "mission", "--logdir", str(tmp_path)]
    first = Trainer(config(*flags, "--total-steps", "1024", "--run-name", "r"), str(tmp_path / "r"))
    first.train()
    saved = first.obs_norm.state()
    import derl_rnn

    derl_rnn.train(config(*flags, "--total-steps", "2048"), resume=str(tmp_path / "r"))
    again = Trainer(config(*flags, "--total-steps", "2048"), str(tmp_path / "r"), resume=True)
    assert again.env_steps == 2048
    assert set(again.obs_norm.state()) == set(saved) == {"pos.mean", "pos.var", "pos.count"}
    assert again.obs_norm.state()["pos.count"] > saved["pos.count"]
