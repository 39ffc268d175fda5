"""``--env-wrappers``: the user's wrappers around the env, in order, recorded in ``config.json`` and
applied wherever the env is made; one that cannot be imported or built is one line, exit 2,
nothing written. And MiniGrid's own wrappers, with derl_rnn's ``NavigationActions`` and
``MemoryCueInView``."""

import json

import gymnasium as gym
import numpy as np
import pytest

from derl_rnn.analysis.agent import Agent
from derl_rnn.cli import parse_config, to_argv
from derl_rnn.data.spaces import obs_parts
from derl_rnn.envs.make import make_env
from derl_rnn.envs.pipeline import make_training_envs
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.nets.obs_encoder import ObsEncoder
from derl_rnn.run import main
from derl_rnn.run_files.run_folder import read_config, write_config
from derl_rnn.trainer import Trainer
from tests.helpers import config, requires_extra

OFFSET = "tests.test_env_wrappers:Offset"
TWO = json.dumps([OFFSET, {OFFSET: {"shift": 10.0}}])
NAVIGATION = "derl_rnn.envs.wrappers:NavigationActions"
CUE_IN_VIEW = "derl_rnn.envs.wrappers:MemoryCueInView"
MEMORY = ["--env", "minigrid:MiniGrid-MemoryS9-v0", "--drop-obs", "mission"]


class Offset(gym.ObservationWrapper):
    """The observation plus ``shift``: a wrapper of the test's own, with a keyword argument."""

    def __init__(self, env: gym.Env, shift: float = 1.0):
        super().__init__(env)
        self.shift = shift

    def observation(self, observation):
        return observation + np.float32(self.shift)


def offsets(env: gym.Env) -> list[float]:
    """The shifts of the Offset wrappers around ``env``, innermost first."""
    found = []
    while isinstance(env, gym.Wrapper):
        if isinstance(env, Offset):
            found.append(env.shift)
        env = env.env
    return found[::-1]


def test_wrappers_wrap_in_order_with_their_kwargs():
    env = make_env(EnvSpec.of(config("--env", "CartPole-v1", "--env-wrappers", TWO)))
    plain = gym.make("CartPole-v1")
    assert offsets(env) == [1.0, 10.0]
    np.testing.assert_allclose(env.reset(seed=3)[0], plain.reset(seed=3)[0] + 11, rtol=1e-6)


def test_config_json_the_launcher_s_flags_and_resume_keep_them(tmp_path):
    cfg = config("--env", "CartPole-v1", "--env-wrappers", TWO)
    write_config(cfg, str(tmp_path))
    assert read_config(str(tmp_path)) == cfg
    assert json.load(open(tmp_path / "config.json"))["env_wrappers"] == json.loads(TWO)
    assert parse_config(to_argv(cfg))[0] == cfg
    assert parse_config(["--resume", str(tmp_path)])[0].env_wrappers == json.loads(TWO)
    with pytest.raises(SystemExit) as stop:
        parse_config(["--resume", str(tmp_path), "--env-wrappers", "[]"])
    assert stop.value.code == 2


def test_a_config_json_from_before_the_flag_loads_without_wrappers(tmp_path):
    values = config("--env", "CartPole-v1").to_dict()
    del values["env_wrappers"]
    (tmp_path / "config.json").write_text(json.dumps(values))
    assert read_config(str(tmp_path)).env_wrappers == []


@pytest.mark.parametrize(
    "wrappers, named",
    [
        (["no_such_module:Wrapper"], "no_such_module:Wrapper"),
        (["gymnasium.wrappers:NoSuchWrapper"], "gymnasium.wrappers:NoSuchWrapper"),
        ([{OFFSET: {"no_such_kwarg": 1}}], OFFSET),
        (["gymnasium.wrappers:TimeLimit"], "gymnasium.wrappers:TimeLimit"),  # its max_episode_steps missing
        ([NAVIGATION], NAVIGATION),  # not a MiniGrid env
        ([CUE_IN_VIEW], CUE_IN_VIEW),  # not MiniGrid's Memory task
        (["no colon"], "no colon"),
        ([{OFFSET: 1}], OFFSET),
    ],
)
def test_a_wrapper_that_cannot_be_imported_or_built_is_one_line_and_nothing_is_written(
    tmp_path, capsys, wrappers, named
):
    logdir = tmp_path / "runs"
    argv = ["--env", "CartPole-v1", "--env-wrappers", json.dumps(wrappers), "--logdir", str(logdir)]
    try:
        code = main(argv)
    except SystemExit as stop:  # refused while parsing
        code = stop.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and not logdir.exists()
    assert len(err.splitlines()) == 1 and named in err and "--env-wrappers" in err, err


@pytest.mark.parametrize("vec_env", ["mujoco", "envpool"])
def test_the_envs_stepped_without_gymnasium_refuse_wrappers(vec_env):
    with pytest.raises(SystemExit):
        config("--env-wrappers", json.dumps([OFFSET]), "--vec-env", vec_env)
    assert config("--env-wrappers", json.dumps([OFFSET])).vec_backend == "serial"


def test_async_envs_are_made_with_the_wrappers():
    spec = EnvSpec.of(config("--env", "CartPole-v1", "--env-wrappers", TWO, "--vec-env", "async", "--num-envs", "2"))
    envs = make_training_envs(spec, 2)
    try:
        obs = envs.reset(seed=5)
    finally:
        envs.close()
    plain = gym.make_vec("CartPole-v1", 2, vectorization_mode="sync").reset(seed=5)[0]
    np.testing.assert_allclose(obs, plain + 11, rtol=1e-6)


@pytest.mark.slow
def test_a_trained_run_s_evaluation_makes_the_wrapped_env(tmp_path):
    cfg = config(
        *("--env", "CartPole-v1", "--env-wrappers", TWO, "--num-envs", "2", "--steps-per-env", "8"),
        *("--total-steps", "16", "--logdir", str(tmp_path), "--run-name", "r"),
    )
    Trainer(cfg, str(tmp_path / "r")).train()
    assert offsets(Agent.load(str(tmp_path / "r")).make_env()) == [1.0, 10.0]


@pytest.mark.parametrize("side", [3, 5])
def test_minigrid_s_view_size_wrapper_gives_a_view_the_cnn_takes(side):
    requires_extra("minigrid", "minigrid")
    view = json.dumps([{"minigrid.wrappers:ViewSizeWrapper": {"agent_view_size": side}}])
    env = make_env(EnvSpec.of(config(*MEMORY, "--env-wrappers", view)))
    assert env.observation_space["image"].shape == (side, side, 3)
    obs = {k: np.asarray(v)[None] for k, v in env.reset(seed=0)[0].items()}
    features = ObsEncoder(obs_parts(env.observation_space))(obs)
    assert features.shape[0] == 1 and np.all(np.isfinite(features))


def test_navigation_actions_are_minigrid_s_left_right_and_forward():
    requires_extra("minigrid", "minigrid")
    env = make_env(EnvSpec.of(config(*MEMORY, "--env-wrappers", json.dumps([NAVIGATION]))))
    plain = gym.make("MiniGrid-MemoryS9-v0")
    assert env.action_space == gym.spaces.Discrete(3)
    env.reset(seed=1)
    plain.reset(seed=1)
    for action in [2, 0, 2, 1, 1, 2]:  # forward, left, forward, right, right, forward
        env.step(action)
        plain.step(action)
        assert env.unwrapped.agent_pos == plain.unwrapped.agent_pos
        assert env.unwrapped.agent_dir == plain.unwrapped.agent_dir
    names = [plain.unwrapped.actions(a).name for a in range(3)]
    assert names == ["left", "right", "forward"]


def test_memory_cue_in_view_starts_every_episode_seeing_the_cue():
    requires_extra("minigrid", "minigrid")
    wrappers = json.dumps([CUE_IN_VIEW, "minigrid.wrappers:ImgObsWrapper"])
    env = make_env(EnvSpec.of(config(*MEMORY[:2], "--env-wrappers", wrappers)))
    task = env.unwrapped
    cues = set()
    for episode in range(20):
        view, _ = env.reset(seed=episode) if episode < 10 else env.reset()  # seeded, then the env's own draws
        cue = task.grid.get(1, task.height // 2 - 1)
        assert task.agent_pos[0] == 1 and task.in_view(1, task.height // 2 - 1)
        assert (task.grid.encode()[1, task.height // 2 - 1] == cue.encode()).all()
        assert cue.encode()[0] in view[..., 0]  # the cue's object code is in the view the policy gets
        cues.add(type(cue).__name__)
    assert cues == {"Key", "Ball"}  # both cues still occur
    _, reward, terminated, _, _ = env.step(2)  # and the episode is the task's own: a step forward
    assert (task.agent_pos[0], reward, terminated) == (2, 0, False)
