"""Continuous-time cells: forward against numpy, gradients, adjoint, saving, graphs.

Small sizes and float64 where accuracy is the point; the whole file runs in well
under a minute on two cores.
"""

import dataclasses
import json
import subprocess
import sys

import keras
import numpy as np
import pytest
import tensorflow as tf

from derl_rnn import config
from derl_rnn.cells.make import make_cell
from derl_rnn.cells.ode import Integration, integrate, resolve
from derl_rnn.cells.registry import KINDS
from tests.helpers import assert_keras_file_round_trip, directional_derivatives, loss_and_grads, np_integrate

ODE_KINDS = ("ltc", "ltc_report", "ltc_tanh", "ctrnn", "node", "rnnode")
N_IN, UNITS, BATCH, SEQ = 3, 4, 2, 3


def solvers_of(kind):
    return ("euler", "rk4", "dopri") + (("semi_implicit",) if kind.startswith("ltc") else ())


# ---- an independent numpy model of each cell ------------------------------------------------


def softplus(v):
    return np.log1p(np.exp(v))


def np_flow(kind, w, x, inputs):
    pre = inputs @ w["w_in"] + x @ w["w_rec"] + w["bias"]
    if kind == "node":
        return np.tanh(pre)
    if kind == "rnnode":
        return np.tanh(pre) - x  # leak rate gamma = 1
    if kind == "ctrnn":
        return -x / softplus(w["tau_raw"]) + np.tanh(pre)
    f = ltc_activation(kind, pre)
    return -x * ltc_decay(kind, w) + f * (w["reversal"] - x) + ltc_rest(kind, w)


def ltc_rest(kind, w):
    """The centred LTC's resting drive e / tau (0 for the others)."""
    return w["rest"] / softplus(w["tau_raw"]) if kind == "ltc" else 0.0


def ltc_decay(kind, w):
    """The LTC's leak rate 1/tau, plus gamma = 1 for the tanh LTC."""
    return 1 / softplus(w["tau_raw"]) + (1.0 if kind == "ltc_tanh" else 0.0)


def ltc_activation(kind, pre):
    return np.tanh(pre) if kind == "ltc_tanh" else 1 / (1 + np.exp(-pre))


def np_step(kind, w, x, inputs, solver, unfolds, dt=1.0):
    """One env step in numpy: the same scheme, or fine rk4 as the exact solution."""

    def implicit(x, h):
        g = ltc_activation(kind, inputs @ w["w_in"] + x @ w["w_rec"] + w["bias"])
        return (x + h * (g * w["reversal"] + ltc_rest(kind, w))) / (1 + h * (ltc_decay(kind, w) + g))

    return np_integrate(lambda v: np_flow(kind, w, v, inputs), x, solver, unfolds, dt, implicit)


def weights_of(cell):
    return {v.name: v.numpy() for v in cell.weights}


def build_cell(kind, dtype="float64", seed=0, **options):
    keras.utils.set_random_seed(seed)
    cell = make_cell(kind, UNITS, **options)
    cell = type(cell).from_config({**cell.get_config(), "dtype": dtype})
    cell.build((None, N_IN))
    return cell


def data(seed=1, dtype=np.float64, state_scale=1.0):
    """A (batch, seq, n_in) input and a (batch, units) initial state, N(0, 1) and N(0, state_scale)."""
    rng = np.random.default_rng(seed)
    seq, x0 = rng.normal(size=(BATCH, SEQ, N_IN)), state_scale * rng.normal(size=(BATCH, UNITS))
    return seq.astype(dtype), x0.astype(dtype)


def dopri_slow(cases: list) -> list:
    """The adaptive solver's cases (tuples, or one solver's name) take seconds each: the quick loop
    leaves them to the full suite."""
    params = [c if isinstance(c, tuple) else (c,) for c in cases]
    return [pytest.param(*p, marks=pytest.mark.slow) if "dopri" in p else c for p, c in zip(params, cases)]


# ---- forward -----------------------------------------------------------------------------


@pytest.mark.parametrize("kind,solver", dopri_slow([(k, s) for k in ODE_KINDS for s in solvers_of(k)]))
def test_forward_matches_numpy(kind, solver):
    """A 3-step sequence through keras.layers.RNN equals the numpy scheme step by step."""
    options = dict(rtol=1e-8, atol=1e-8) if solver == "dopri" else {}
    cell = build_cell(kind, solver=solver, **options)
    seq, x0 = data()
    out = keras.layers.RNN(cell, return_sequences=True, dtype=cell.dtype_policy)(seq, initial_state=[x0]).numpy()
    w, x = weights_of(cell), x0
    for t in range(SEQ):
        if kind == "node":
            x = seq[:, t] @ w["w_proj"] + w["b_proj"]
        x = np_step(kind, w, x, seq[:, t], solver, 6)
        # TFP's dopri interpolates its dense output at dt, which costs accuracy beyond rtol/atol
        np.testing.assert_allclose(out[:, t], x, rtol=1e-5 if solver == "dopri" else 1e-12, atol=1e-6)


def test_rk4_is_fourth_order():
    """Halving the rk4 step cuts the error about 16 times (once h is small: 1/8 .. 1/32)."""
    cell = build_cell("ltc", solver="rk4")
    seq, x0 = data(state_scale=0.0)
    w, inputs = weights_of(cell), seq[:, 0]
    exact = np_step("ltc", w, x0, inputs, "rk4", 4096)
    errors = []
    for unfolds in (8, 16, 32):
        cell.options = dataclasses.replace(cell.options, unfolds=unfolds)
        errors.append(np.abs(cell(inputs, [x0])[0].numpy() - exact).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 13) & (ratios < 20)), (errors, ratios)


# ---- gradients ---------------------------------------------------------------------------


def with_options(cell, **changes):
    cell.options = dataclasses.replace(cell.options, **changes)
    return cell


# the adjoint's backward solve takes seconds: the quick loop checks it on the ltc alone
GRAD_CASES = dopri_slow(
    [
        (k, "rk4", g) if k == "ltc" or g == "bptt" else pytest.param(k, "rk4", g, marks=pytest.mark.slow)
        for k in ODE_KINDS
        for g in ("bptt", "adjoint")
    ]
    + [("ltc", "euler", "bptt"), ("ltc", "semi_implicit", "bptt"), ("ltc", "dopri", "bptt")]
)


@pytest.mark.parametrize("kind,solver,grad", GRAD_CASES)
def test_gradients_match_finite_differences(kind, solver, grad):
    """Directional derivative along a random direction in (inputs, x0, weights), float64.

    bptt is the exact gradient of the discretised map, so it must match to FD
    accuracy; the adjoint is the gradient of the exact flow, off by O(h^4) for rk4.
    It starts from a small state, as episodes do (from zero). dopri's adjoint is
    checked against its bptt in test_adjoint_matches_bptt; dopri runs one env step
    because TFP's loop is slow eagerly.
    """
    options = dict(rtol=1e-8, atol=1e-8) if solver == "dopri" else {}
    cell = build_cell(kind, solver=solver, grad=grad, **options)
    seq, x0 = data(state_scale=1.0 if grad == "bptt" else 0.1)
    seq = seq[:, :1] if solver == "dopri" else seq
    analytic, numeric = directional_derivatives(loss_and_grads, cell, seq, x0)
    tol = 1e-6 if grad == "bptt" and solver != "dopri" else 1e-4
    assert abs(analytic - numeric) <= tol * abs(numeric), (analytic, numeric)


def relative_error(a, b):
    num = np.sqrt(sum(np.sum((x.numpy() - y.numpy()) ** 2) for x, y in zip(a, b)))
    return num / np.sqrt(sum(np.sum(y.numpy() ** 2) for y in b))


@pytest.mark.parametrize("kind", ODE_KINDS)
@pytest.mark.parametrize("solver", dopri_slow(["rk4", "dopri", "euler"]))
def test_adjoint_matches_bptt(kind, solver):
    """Relative error of all gradients, adjoint vs bptt, from a zero state (an episode start).

    rk4 (6 unfolds) and dopri (tol 1e-8) must agree to 1e-4; euler's continuous
    adjoint is only first order, so it is measured (printed with -s) and bounded loosely.
    From a random N(0, 1) state the LTC's rk4 figure rises to ~3e-4 at 6 unfolds
    and ~1e-5 at 12.
    """
    options = dict(rtol=1e-8, atol=1e-8) if solver == "dopri" else {}
    cell = build_cell(kind, solver=solver, **options)
    seq, x0 = data(state_scale=0.0)
    seq = seq[:, :1] if solver == "dopri" else seq  # one env step: TFP is slow eagerly
    bptt = loss_and_grads(cell, seq, x0)[1]
    adjoint = loss_and_grads(with_options(cell, grad="adjoint"), seq, x0)[1]
    err = relative_error(adjoint, bptt)
    print(f"adjoint vs bptt, {kind} {solver}: relative error {err:.2e}")
    assert err <= (0.5 if solver == "euler" else 1e-4)


# ---- graphs, saving, validation ------------------------------------------------------------

GRAPH_CASES = dopri_slow(
    [
        pytest.param("ltc", "rk4", "adjoint", False, marks=pytest.mark.slow),
        pytest.param("node", "rk4", "adjoint", False, marks=pytest.mark.slow),
        ("ltc", "dopri", "bptt", False),
        pytest.param("ltc", "rk4", "bptt", True, marks=pytest.mark.slow),  # seconds of XLA compile each
        pytest.param("ltc", "rk4", "adjoint", True, marks=pytest.mark.slow),
        ("ltc", "semi_implicit", "bptt", True),
        ("ltc", "dopri", "adjoint", True),
    ]
)


@pytest.mark.parametrize("kind,solver,grad,jit", GRAPH_CASES)
def test_rnn_in_tf_function_and_jit(kind, solver, grad, jit):
    """Gradient of keras.layers.RNN(cell) in tf.function (or XLA) equals eager, float32.

    The adjoint cases guard the graph-only pitfalls (captured weights, captured
    tensors in the backward FuncGraph). XLA cannot compile the backward pass of
    dopri+bptt (TFP's adaptive loop has no maximum_iterations), so it is not listed.
    """
    cell = build_cell(kind, dtype="float32", solver=solver, grad=grad)
    assert cell.options.xla_differentiable == ((solver, grad) != ("dopri", "bptt"))
    seq, x0 = data(dtype=np.float32)
    seq = seq[:, :1] if solver == "dopri" else seq  # TFP's loop is slow to trace and to run eagerly
    eager = loss_and_grads(cell, seq, x0)[1]
    graph = tf.function(loss_and_grads, jit_compile=jit)(cell, seq, x0)[1]
    assert relative_error(graph, eager) < 1e-5


@pytest.mark.parametrize("kind", ODE_KINDS)
def test_keras_file_round_trip(kind, tmp_path):
    """A model with RNN(cell) saved to .keras loads with its options and gives identical outputs."""
    keras.utils.set_random_seed(0)
    cell = make_cell(kind, UNITS, solver="euler", unfolds=3, rtol=1e-4)
    assert_keras_file_round_trip(cell, data(dtype=np.float32)[0], tmp_path)


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_builds_and_steps(kind):
    cell = make_cell(kind, UNITS)
    out = keras.layers.RNN(cell)(data(dtype=np.float32)[0])
    assert out.shape == (BATCH, UNITS)


@pytest.mark.parametrize(
    "kind,options,message",
    [
        ("ltc", dict(solver="midpoint"), "midpoint"),
        ("gru", dict(solver="midpoint"), "midpoint"),
        ("ltc", dict(unfolds=0), "unfolds"),
        ("ltc", dict(unfolds=2.5), "unfolds"),
        ("ctrnn", dict(grad="reverse"), "reverse"),
        ("node", dict(rtol=0.0), "rtol"),
        ("rnnode", dict(atol=-1e-3), "atol"),
        ("ltc", dict(dt=0), "dt"),
        ("ctrnn", dict(solver="semi_implicit"), "LTC"),
        ("ltc", dict(solver="semi_implicit", grad="adjoint"), "adjoint"),
        ("mlp", {}, "mlp"),
    ],
)
def test_bad_values_raise(kind, options, message):
    with pytest.raises(ValueError, match=message):
        make_cell(kind, UNITS, **options)


def test_bad_units_raise():
    with pytest.raises(ValueError, match="units"):
        make_cell("ltc", 0)


def test_rnnode_state_stays_bounded_for_any_recurrent_weights():
    """The RNN-ODE's leak keeps |x_i| <= 1 from a zero start over a long episode, even with large
    random W_rec and inputs; without it the state drifts by up to dt per env step."""
    cell = build_cell("rnnode", seed=3)
    rng = np.random.default_rng(4)
    cell.w_rec.assign(3.0 * rng.normal(size=(UNITS, UNITS)))
    step = tf.function(lambda inputs, x: cell(inputs, [x])[0])  # one trace, not 300 eager steps
    x = np.zeros((BATCH, UNITS))
    for _ in range(300):
        x = step(5.0 * rng.normal(size=(BATCH, N_IN)), x).numpy()
        assert np.abs(x).max() <= 1.0 + 1e-9


def test_node_starts_from_zero_projection():
    """At initialisation the Neural ODE's x(0) is 0 for every input, so its output is the flow alone,
    within dt of the origin."""
    cell = build_cell("node")
    seq, x0 = data()
    out = cell(seq[:, 0] * 10, [x0])[0].numpy()
    assert np.abs(out).max() <= cell.options.dt


def test_centred_ltc_rests_at_zero_with_spread_time_constants():
    """At its initial weights a zero input leaves a zero state at zero (the report's LTC's drifts to
    about A/3); |A_i| = 2.5 for every neuron; tau_i within [1, 10]."""
    keras.utils.set_random_seed(0)
    cell, plain = make_cell("ltc", 16), make_cell("ltc_report", 16)
    zeros = tf.zeros((1, N_IN))
    rest = cell(zeros, [tf.zeros((1, 16))])[0].numpy()
    drift = plain(zeros, [tf.zeros((1, 16))])[0].numpy()
    np.testing.assert_allclose(rest, 0.0, atol=1e-6)
    assert np.abs(drift).max() > 0.05
    np.testing.assert_array_equal(np.abs(cell.reversal.numpy()), 2.5)
    tau = cell.tau.numpy()
    assert tau.min() >= 1.0 - 1e-5 and tau.max() <= 10.0 + 1e-4 and tau.max() / tau.min() > 3


def test_a_wired_ltc_keeps_to_its_synapses_through_training_and_outputs_its_motor_neurons(tmp_path):
    """An AutoNCP-wired LTC: W_in and W_rec are 0 where the wiring has no synapse and stay 0 through
    Adam steps while the others move; its step is the numpy model's with the masked weights, and
    its outputs are the motor neurons 0 .. 1; the wiring survives a Keras file."""
    wiring = dict(kind="autoncp", output_size=2, seed=4)
    keras.utils.set_random_seed(0)
    cell = make_cell("ltc", 8, wiring=wiring)
    cell = type(cell).from_config({**cell.get_config(), "dtype": "float64"})
    cell.build((None, N_IN))
    masks = cell.masks
    assert 0 < masks["w_rec"].mean() < 0.6 and 0 < masks["w_in"].mean() < 1 and cell.output_size == 2
    seq, x0 = data()[0], np.random.default_rng(2).normal(size=(BATCH, 8))
    out, [state] = cell(seq[:, 0], [x0])
    w = weights_of(cell)
    expected = np_step("ltc", w, x0, seq[:, 0], "semi_implicit", 3)  # the ltc's auto solver
    np.testing.assert_allclose(state.numpy(), expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(out.numpy(), state.numpy()[:, :2])
    rnn = keras.layers.RNN(cell, return_sequences=True, dtype=cell.dtype_policy)
    before = {name: getattr(cell, name).numpy() for name in masks}
    opt = keras.optimizers.Adam(learning_rate=0.05)
    for _ in range(3):
        with tf.GradientTape() as tape:
            loss = tf.reduce_sum(tf.sin(3 * rnn(seq)))
        opt.apply(tape.gradient(loss, cell.trainable_variables), cell.trainable_variables)
    for name, mask in masks.items():
        value = getattr(cell, name).numpy()
        assert np.all(value[mask == 0] == 0) and np.abs(value - before[name])[mask == 1].max() > 1e-3, name
    assert_keras_file_round_trip(cell, seq, tmp_path)


# ---- the package alone ---------------------------------------------------------------------


@pytest.mark.slow
def test_the_cells_import_without_the_rest_of_derl_rnn():
    """derl_rnn.cells and every cell module need TensorFlow and Keras, not derl_rnn's config."""
    modules = ("ode", "wiring", "cfc", "cfc_wired", "ctrnn", "ltc", "ltc_centred", "ltc_synaptic", "node")
    modules += ("registry", "make")
    code = "import sys; " + "".join(f"import derl_rnn.cells.{m}; " for m in modules)
    code += "import json; print(json.dumps([m for m in sys.modules if m.startswith('derl_rnn')]))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = json.loads(out.strip().splitlines()[-1])
    assert "derl_rnn.config" not in loaded
    assert all(m == "derl_rnn" or m.startswith("derl_rnn.cells") for m in loaded), loaded


def test_the_config_s_ode_options_are_the_cells_integration_options():
    """``OdeOptions`` (the command line's) holds what ``cells.ode.resolve`` takes, with the same defaults."""
    ode_fields = [f.name for f in dataclasses.fields(config.OdeOptions)]
    assert ode_fields == [f.name for f in dataclasses.fields(Integration)]
    assert dataclasses.asdict(config.OdeOptions()) == {
        **dataclasses.asdict(resolve()),
        "solver": "auto",
        "unfolds": None,
    }


@pytest.mark.slow  # TFP's loop is slow eagerly: seconds per solve
def test_tfp_private_solve_is_solve_without_its_adjoint():
    """dopri + bptt differentiates through TFP's private ``Solver._solve`` (TFP has no public solve
    without its adjoint). It must stay the public ``solve``'s adaptive loop: the same states bit for
    bit, and a gradient that autodiff takes through its steps (their finite difference), not the
    adjoint's, which at loose tolerances is far from it."""
    x0, u = tf.constant([[1.0, -0.5]], tf.float64), tf.constant([[0.3, 0.1]], tf.float64)

    def solve(k, grad):
        k = tf.constant(k, tf.float64)
        with tf.GradientTape() as tape:
            tape.watch(k)
            options = resolve(solver="dopri", grad=grad, rtol=1e-2, atol=1e-2, unfolds=2)
            x = integrate(lambda x, u, p: tf.sin(x + u) - p[0] * x, x0, u, [k], options)
            total = tf.reduce_sum(x)
        return x.numpy(), tape.gradient(total, k).numpy()

    (state, bptt), (adjoint_state, adjoint) = solve(0.7, "bptt"), solve(0.7, "adjoint")
    np.testing.assert_array_equal(state, adjoint_state)
    eps = 1e-6
    numeric = (solve(0.7 + eps, "bptt")[0].sum() - solve(0.7 - eps, "bptt")[0].sum()) / (2 * eps)
    assert abs(bptt - numeric) <= 1e-8 * abs(numeric) and abs(adjoint - bptt) > 0.1 * abs(bptt), (bptt, adjoint)
