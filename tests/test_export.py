"""The exported SavedModel acts as the evaluation Agent does, in a process that cannot import derl_rnn,
for every policy kind; ONNX Runtime agrees with it; a process without the run's env exports it; bad
input stops with one line and writes nothing."""

import importlib.util
import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from derl_rnn.analysis.agent import Agent
from derl_rnn.cells.registry import ode_kinds
from derl_rnn.export import ONNX_FILE, main
from derl_rnn.run_files.run_folder import write_config
from tests.helpers import config, requires_extra, saved_run

STEPS = 300  # an untrained policy fails within ~10 steps: 300 steps cross many resets
PROBES = 256  # a batch of observations and states
# every kind on the MuJoCo cart-pole, each fixed-step solver and the adjoint once, a masked and a
# discrete policy without normalisation
CASES = {
    "mlp": ["--policy", "mlp"],
    "gru": ["--policy", "gru"],
    "gru-head-units": ["--policy", "gru", "--head-units", "[8, 8]"],
    "lstm-masked": ["--policy", "lstm", "--mask-obs", "1,3"],
    "cfc": ["--policy", "cfc"],
    **{kind: ["--policy", kind] for kind in ode_kinds()},
    "ltc-rk4": ["--policy", "ltc", "--solver", "rk4"],
    "ctrnn-euler-adjoint": ["--policy", "ctrnn", "--solver", "euler", "--grad", "adjoint"],
    "gru-discrete": ["--policy", "gru", "--env", "CartPole-v1", "--norm-obs", "false"],
    "cfc-autoncp": ["--policy", "cfc", "--units", "8", "--wiring", "autoncp", "--wiring-args", '{"output_size": 1}'],
    "ltc-autoncp": ["--policy", "ltc", "--units", "8", "--wiring", "autoncp", "--wiring-args", '{"output_size": 1}'],
    "ltc_synaptic-autoncp": [
        *("--policy", "ltc_synaptic", "--solver", "semi_implicit", "--critic", "mlp"),
        *("--wiring", "autoncp", "--wiring-args", '{"output_size": 2, "seed": 3}'),
    ],
}

# Rolls each exported policy in its env with TensorFlow and gymnasium alone. derl_rnn cannot be
# imported there (a finder ahead of the editable install's refuses it), so the SavedModel must need none of it.
CHILD = """
import json, sys

class NoDerl:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "derl_rnn":
            raise ModuleNotFoundError("derl_rnn is not importable here")

sys.meta_path.insert(0, NoDerl())
try:
    import derl_rnn
    sys.exit("derl_rnn was importable")
except ImportError:
    pass
import gymnasium as gym
import numpy as np
import tensorflow as tf

for model, env_id, out in json.loads(sys.argv[1]):
    policy = tf.saved_model.load(model)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    state = policy.initial_state(1)
    rec = {"obs": [], "action": [], "next_state": [], "done": []}
    for _ in range(STEPS):
        action, state = policy.step(obs[None], state)  # the env's own dtype (float64 for MuJoCo's)
        action = action.numpy()[0]
        rec["obs"].append(obs)
        rec["action"].append(action)
        rec["next_state"].append(state.numpy()[0])
        obs, _, term, trunc, _ = env.step(action)
        rec["done"].append(term or trunc)
        if term or trunc:
            obs, _ = env.reset()
            state = policy.initial_state(1)
    np.savez(out, **rec)
assert "derl_rnn" not in sys.modules
""".replace("STEPS", str(STEPS))


def perturb(t):
    """Normalisation statistics that are not the identity, every weight off its initial value (the
    zero-initialised ones too), and an action head fitted so that the actions for raw observations
    from N(0, 1) and states from N(0, 0.5) spread about 0 with a std of 2: some get clipped to the
    cart-pole's +-3."""
    rng = np.random.default_rng(0)
    policy, rms = t.policy, t.obs_norm.rms[""]  # the one Box part
    rms.mean, rms.var, rms.count = rng.normal(0, 0.1, rms.mean.shape), rng.uniform(0.01, 0.5, rms.var.shape), 1e3
    for v in policy.weights:
        v.assign(v.numpy() + rng.normal(0, 0.3, v.shape))
    obs = t.obs_norm(rng.normal(size=(PROBES, policy.obs_dim)))
    state = rng.normal(0, 0.5, (PROBES, policy.actor.state_size)).astype(np.float32)
    feat = policy.actor.advance(obs, state)[0]
    for layer in policy.pi_body:  # --head-units
        feat = layer(feat)
    feat = feat.numpy()
    kernel = rng.normal(size=policy.pi_head.kernel.shape)
    out = feat @ kernel
    policy.pi_head.kernel.assign(kernel * 2 / out.std())
    policy.pi_head.bias.assign(-out.mean(0) * 2 / out.std())


QUICK = ("lstm-masked",)  # the quick loop's: a state and a mask


def case_params() -> list:
    return [name if name in QUICK else pytest.param(name, marks=pytest.mark.slow) for name in CASES]


@pytest.fixture(scope="module")
def exported(tmp_path_factory, request):
    """case -> (run folder, export folder, the exported policy's recorded roll), for the cases this
    session runs (the quick loop's three, or every one)."""
    selected = {
        item.callspec.params["case"]
        for item in request.session.items
        if item.module is request.module and "case" in getattr(getattr(item, "callspec", None), "params", {})
    } or {QUICK[0]}  # the bad-input test alone needs one run folder
    onnx = ["--onnx"] if importlib.util.find_spec("tf2onnx") else []
    cases, jobs = {}, []
    for name, flags in CASES.items():
        if name not in selected:
            continue
        root = tmp_path_factory.mktemp(name)
        run_dir, out_dir = saved_run(root / "run", *flags, "--units", "8", edit=perturb), str(root / "export")
        assert main([run_dir, out_dir, *onnx]) == 0
        cases[name] = run_dir, out_dir, str(root / "roll.npz")
        jobs.append((out_dir, config(*flags).env, cases[name][2]))
    cwd = tmp_path_factory.mktemp("child")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([sys.executable, "-I", "-c", CHILD, json.dumps(jobs)], cwd=cwd, env=env, check=True)
    return {name: (run_dir, out_dir, dict(np.load(roll))) for name, (run_dir, out_dir, roll) in cases.items()}


@pytest.mark.parametrize("case", case_params())
def test_exported_policy_acts_as_the_agent(exported, case):
    run_dir, _, roll = exported[case]
    agent = Agent.load(run_dir)
    actions, states = [], []
    for obs, done in zip(roll["obs"], roll["done"]):  # raw: the step masks what the run's env hid
        actions.append(agent.act(obs)[0])
        states.append(agent.state[0, : agent.actor_size])
        if done:
            agent.reset()
    actions = np.reshape(actions, roll["action"].shape)
    np.testing.assert_allclose(roll["action"], actions, rtol=0, atol=1e-5)
    if agent.actor_size:
        np.testing.assert_allclose(roll["next_state"], states, rtol=0, atol=1e-5)
    else:  # the MLP's placeholder state stays zero
        assert roll["next_state"].shape == (STEPS, 1) and not roll["next_state"].any()
    assert roll["done"].any()  # the state is reset between episodes


@pytest.mark.parametrize("case", case_params())
def test_exported_policy_answers_a_batch_as_the_agent_probes_it(exported, case):
    import tensorflow as tf

    run_dir, out_dir, _ = exported[case]
    agent, model = Agent.load(run_dir), tf.saved_model.load(out_dir)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(PROBES, agent.policy.obs_dim)).astype(agent.make_env().observation_space.dtype)
    state = np.zeros((PROBES, agent.policy.state_size), np.float32)
    state[:, : agent.actor_size] = rng.normal(0, 0.5, (PROBES, agent.actor_size))
    action, _, next_state = agent.probe(obs, state)
    ours, our_next = model.step(obs, state[:, : agent.actor_size] if agent.actor_size else model.initial_state(PROBES))
    np.testing.assert_allclose(ours.numpy().reshape(action.shape), action, rtol=0, atol=1e-5)
    np.testing.assert_allclose(our_next.numpy()[:, : agent.actor_size], next_state[:, : agent.actor_size], atol=1e-5)
    if agent.policy.discrete:
        assert set(np.unique(action)) == {0, 1}
    else:  # the clipping is exercised, and so is the inside of the range
        assert 0 < np.mean(np.abs(action) == agent.action_space.high) < 0.5


@pytest.mark.parametrize("case", case_params())
def test_onnx_runtime_acts_as_the_saved_model(exported, case):
    requires_extra("onnx", "tf2onnx")
    ort = requires_extra("onnx", "onnxruntime")
    _, out_dir, roll = exported[case]
    session = ort.InferenceSession(os.path.join(out_dir, ONNX_FILE), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["obs", "state"]
    width = session.get_inputs()[1].shape[1]
    state = np.zeros((1, width), np.float32)
    for obs, action, done in zip(roll["obs"], roll["action"], roll["done"]):
        ours, state = session.run(["action", "next_state"], {"obs": obs[None], "state": state})
        np.testing.assert_allclose(ours[0], action, rtol=0, atol=1e-5)
        if done:
            state = np.zeros_like(state)


class OnlyHere(gym.Env):
    """An env that this module registers, so a process that exports or evaluates its runs does not
    have it: a Dict of a float64 Box and a Discrete with a start; a bounded Box action."""

    def __init__(self):
        pos = gym.spaces.Box(-np.inf, np.inf, (3,), np.float64)
        self.observation_space = gym.spaces.Dict({"pos": pos, "cue": gym.spaces.Discrete(3, start=1)})
        self.action_space = gym.spaces.Box(-0.5, 0.5, (2,), np.float32)

    def _obs(self):
        return {"pos": self.np_random.normal(size=3), "cue": int(self.np_random.integers(1, 4))}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.0, self.t == 8, False, {}


gym.register("OnlyHere-v0", entry_point=OnlyHere)


def spread(t):
    """Weights off their initial values and statistics that are not the identity."""
    rng = np.random.default_rng(0)
    for v in t.policy.weights:
        v.assign(v.numpy() + rng.normal(0, 0.5, v.shape))
    rms = t.obs_norm.rms["pos"]
    rms.mean, rms.var, rms.count = rng.normal(0, 0.5, 3), rng.uniform(0.1, 2, 3), 1e3


@pytest.mark.slow
def test_a_process_without_the_runs_env_exports_it_and_cannot_evaluate_it(tmp_path):
    """The export builds the policy from the run folder's spaces.json; evaluate still needs the env."""
    import tensorflow as tf

    run_dir = saved_run(tmp_path / "run", "--env", "OnlyHere-v0", "--policy", "gru", "--units", "8", edit=spread)
    out_dir, cwd = str(tmp_path / "export"), tmp_path / "elsewhere"
    cwd.mkdir()  # where tests/ is not importable
    environ = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def command(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", *argv], cwd=cwd, env=environ, capture_output=True, text=True)

    exported = command("derl_rnn.export", run_dir, out_dir)
    assert exported.returncode == 0, exported.stderr
    evaluated = command("derl_rnn.evaluate", run_dir)
    err = evaluated.stderr.strip()
    assert evaluated.returncode == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("python -m derl_rnn.evaluate: error: unknown env 'OnlyHere-v0'"), err
    agent, model = Agent.load(run_dir), tf.saved_model.load(out_dir)
    env = agent.make_env()
    obs, _ = env.reset(seed=0)
    state, actions = model.initial_state(1), []
    for _ in range(24):
        ours, state = model.step({k: np.asarray(v)[None] for k, v in obs.items()}, state)  # float64, int64
        actions.append(agent.act(obs)[0])
        np.testing.assert_allclose(ours.numpy()[0], actions[-1], rtol=0, atol=1e-5)
        obs, _, terminated, _, _ = env.step(actions[-1])
        if terminated:
            obs, _ = env.reset()
            agent.reset()
            state = model.initial_state(1)
    assert 0 < np.mean(np.abs(actions) == 0.5) < 1  # clipped, and inside the bounds


def test_bad_input_is_one_line_exit_2_and_writes_nothing(exported, tmp_path, capsys):
    run_dir = next(iter(exported.values()))[0]  # any run folder
    dopri = tmp_path / "dopri"
    dopri.mkdir()
    write_config(config("--policy", "ltc", "--solver", "dopri"), str(dopri))
    (dopri / "checkpoint.npz").write_bytes(b"")  # the solver is refused before the checkpoint is read
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep").write_text("")
    new = tmp_path / "new"
    for argv, words in [
        ([str(tmp_path / "missing"), str(new)], ["missing", "is not a run folder", "config.json"]),
        ([run_dir, str(full)], ["full", "is not an empty folder"]),
        ([str(dopri), str(new)], ["'dopri'", "euler, rk4, semi_implicit"]),
        ([run_dir], ["OUT_DIR"]),
    ]:
        assert exit_status(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and all(w in err[0] for w in words), err
    assert sorted(os.listdir(tmp_path)) == ["dopri", "full"] and os.listdir(full) == ["keep"]
    empty = tmp_path / "empty"
    empty.mkdir()
    ended = subprocess.Popen(["true"])
    ended.wait()
    killed, exporting = tmp_path / f".empty.{ended.pid}.x1", tmp_path / f".empty.{os.getpid()}.x2"
    killed.mkdir()  # left by an export killed before its rename
    exporting.mkdir()  # an export still at work
    assert main([run_dir, str(empty)]) == 0 and "saved_model.pb" in os.listdir(empty)
    assert not killed.exists() and exporting.exists()
    exporting.rmdir()
    assert sorted(os.listdir(tmp_path)) == ["dopri", "empty", "full"]  # no temporary folder left


def exit_status(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as e:  # the command line's own errors
        return e.code
