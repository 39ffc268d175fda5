"""Evaluation and plots on small saved runs: a hand-built policy with a known failure count, and
every figure drawn headless into a non-empty PNG."""

import os

import numpy as np
import pytest

from derl_rnn.analysis import activations, cell_drawing, curves, portraits, responses
from derl_rnn.analysis.agent import Agent
from derl_rnn.analysis.failures import episode_returns, failure_rate
from derl_rnn.analysis.render import RenderError, render_episode
from derl_rnn.evaluate import main as evaluate
from derl_rnn.run_files.logger import Logger
from tests.helpers import saved_run

PNG = b"\x89PNG"


def push_right(t):
    """Action mean 10 whatever the input (clipped to the env's 3), and almost no noise."""
    policy = t.policy
    policy.pi_head.kernel.assign(np.zeros(policy.pi_head.kernel.shape))
    policy.pi_head.bias.assign([10.0])
    policy.log_std.assign([-30.0])


@pytest.fixture(scope="module")
def pusher(tmp_path_factory):
    flags = ("--policy", "mlp", "--norm-obs", "false", "--reward", "cartpole-report")
    return saved_run(tmp_path_factory.mktemp("pusher"), *flags, edit=push_right)


@pytest.fixture(scope="module")
def ltc(tmp_path_factory):
    return Agent.load(saved_run(tmp_path_factory.mktemp("ltc"), "--policy", "ltc", "--units", "3"))


# Pushing with the full force u = 3 from InvertedPendulum-v5's start (angles within 0.01 rad) tips the
# pole past 0.2 rad on the 3rd step of every episode (measured over seeds 0-19, the same for u = 3 from
# any start that close). 128 steps hold 42 whole episodes (126 steps) and 2 steps of a 43rd: 42 failures.
# Each episode earns 2 x (1 - 0.2 * 3^2) - 2 = -3.6 with the report's reward, the 2 extra steps -1.6.
@pytest.mark.parametrize("deterministic, runs", [(True, 20), (False, 3)])
def test_pushing_one_way_fails_every_third_step(pusher, deterministic, runs):
    report = failure_rate(Agent.load(pusher, deterministic=deterministic), runs=runs, steps=128)
    assert report.failures == (42,) * runs and report.total == 42 * runs
    assert report.mean_return == pytest.approx(42 * -3.6 - 1.6)
    assert report.episode_returns == pytest.approx((-3.6,) * 42 * runs)  # the cut 43rd left out


def test_episode_returns_are_cut_at_each_end_and_the_unfinished_one_is_left_out():
    reward = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    ended = np.array([False, True, True, False, False, False])
    assert episode_returns(reward, ended) == [3.0, 3.0]
    assert episode_returns(reward, np.zeros(6, bool)) == []


def test_evaluate_command(pusher, tmp_path, capsys):
    assert evaluate([pusher, "--runs", "2", "--steps", "9"]) == 0
    out = capsys.readouterr().out
    assert "failures per run: 3 3" in out and "total failures: 6 in 2 runs" in out
    assert "episodes ended: 6, mean episode return -3.60" in out
    assert evaluate([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a run folder" in err[0]


def test_render_writes_frames_or_says_why(pusher, tmp_path, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))  # headless, where there is EGL
    try:
        paths = render_episode(Agent.load(pusher), str(tmp_path / "frames"), steps=3)
    except RenderError as e:
        assert "\n" not in str(e) and "MUJOCO_GL" in str(e)
    else:
        print("rendered", paths[-1])
        assert len(paths) == 4 and all(open(p, "rb").read(4) in (PNG, b"GIF8") for p in paths)


@pytest.mark.parametrize(
    "draw", [portraits.plot_portraits, responses.plot_responses, activations.plot_activations, cell_drawing.draw_cell]
)
def test_every_plot_writes_a_png(ltc, tmp_path, draw):
    path = draw(ltc, str(tmp_path / "sub" / "figure.png"))
    assert open(path, "rb").read(4) == PNG


def test_portrait_state_can_be_given(ltc, tmp_path):
    portraits.plot_portraits(ltc, str(tmp_path / "p.png"), state=np.full(ltc.policy.state_size, 0.5))
    with pytest.raises(ValueError, match="entries"):
        portraits.plot_portraits(ltc, str(tmp_path / "p.png"), state=np.zeros(2))


def test_plots_of_neurons_need_neurons(pusher, tmp_path):
    mlp = Agent.load(pusher)
    for draw in (responses.plot_responses, activations.plot_activations):
        with pytest.raises(ValueError, match="no inner state"):
            draw(mlp, str(tmp_path / "x.png"))
    with pytest.raises(ValueError, match="time constants"):
        cell_drawing.draw_cell(mlp, str(tmp_path / "x.png"))


def test_probes_hide_what_the_env_hides(tmp_path):
    """A policy trained with velocities masked never saw them: portraits must not show it any."""
    agent = Agent.load(saved_run(tmp_path, "--policy", "gru", "--units", "3", "--mask-obs", "2,3"))
    obs = np.array([[0.1, 0.05, 0.0, 0.0], [0.1, 0.05, 1.0, -1.0]], np.float32)
    state = np.zeros((2, agent.policy.state_size), np.float32)
    action, value, next_state = agent.probe(obs, state)
    assert action[0] == action[1] and value[0] == value[1]
    np.testing.assert_array_equal(next_state[0], next_state[1])


def test_flow_response_is_next_state_minus_start(ltc):
    nxt, flow = (responses.neuron_responses(ltc, levels=(0.5,), points=3, quantity=q) for q in ("next", "flow"))
    np.testing.assert_allclose(flow, nxt - 0.5, atol=1e-6)


def test_curves_from_csv_and_tensorboard_agree(tmp_path):
    runs = []
    for seed, offset in enumerate((0.0, 100.0)):
        run_dir = tmp_path / f"s{seed}"
        run_dir.mkdir()
        logger = Logger(str(run_dir), 400, "test")
        for step in (100, 200, 300, 400):
            logger.log(step, {"update": step // 100, "episode_return": step + offset, "episode_length": step + offset})
        logger.close()
        runs.append(str(run_dir))
    x, y = curves.read_curve(runs[1])
    assert list(x) == [100, 200, 300, 400] and list(y) == [200, 300, 400, 500]
    assert curves.first_reach(x, y, 350) == 300 and curves.first_reach(x, y, 501) is None
    (tmp_path / "s1" / "progress.csv").unlink()
    tx, ty = curves.read_curve(runs[1], x="update")
    assert list(tx) == [1, 2, 3, 4] and list(ty) == [200, 300, 400, 500]
    grid, mean, low, high = curves.mean_band([curves.read_curve(r) for r in runs], points=4)
    np.testing.assert_allclose(mean, grid + 50)
    np.testing.assert_allclose(low, grid)
    np.testing.assert_allclose(high, grid + 100)
    assert open(curves.plot_curves({"a": runs}, str(tmp_path / "c.png"), threshold=350), "rb").read(4) == PNG


def test_a_wired_cfc_is_drawn_by_its_groups(tmp_path):
    wiring = ("--wiring", "autoncp", "--wiring-args", '{"output_size": 1, "seed": 5}')
    agent = Agent.load(saved_run(tmp_path / "run", "--policy", "cfc", "--units", "8", "--critic", "mlp", *wiring))
    w = cell_drawing.cell_weights(agent)
    cell = agent.policy.actor.cell
    assert {g: list(n) for g, n in w["groups"].items()} == dict(zip(("inter", "command", "motor"), cell.neurons))
    motor, command, inter = (w["groups"][g] for g in ("motor", "command", "inter"))
    assert not w["w_in"][:, motor + command].any() and w["w_in"][:, inter].any()  # the inputs reach inter alone
    assert not w["w_rec"][np.ix_(motor, inter)].any() and w["w_rec"][np.ix_(command, motor)].any()
    assert w["tau"] is None and not w["w_out"][1:].any()
    assert open(cell_drawing.draw_cell(agent, str(tmp_path / "cell.png")), "rb").read(4) == PNG


@pytest.mark.parametrize("kind", ["ltc_synaptic", "ltc"])
def test_a_wired_ltc_is_drawn_by_its_groups(kind, tmp_path):
    flags = ("--policy", kind, "--units", "8", "--critic", "mlp")
    wiring = ("--wiring", "autoncp", "--wiring-args", '{"output_size": 1, "seed": 5}')
    agent = Agent.load(saved_run(tmp_path / "run", *flags, *wiring))
    w = cell_drawing.cell_weights(agent)
    assert sorted(w["groups"]) == ["command", "inter", "motor"] and list(w["groups"]["motor"]) == [0]
    cell = agent.policy.actor.cell
    mask = cell.masks["" if kind == "ltc_synaptic" else "w_rec"]
    assert np.array_equal(w["w_rec"] == 0, mask == 0)  # only the wiring's synapses
    assert not w["w_out"][1:].any() and (w["tau"] > 0).all()  # the motor neuron alone drives the action
    assert open(cell_drawing.draw_cell(agent, str(tmp_path / "cell.png")), "rb").read(4) == PNG
