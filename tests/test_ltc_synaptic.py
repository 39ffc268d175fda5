"""The synaptic LTC (kind "ltc_synaptic"): numpy reference, gradients, constraints, and ncps.keras's LTC.

Small sizes and float64 where accuracy is the point; the comparison with ncps
(float32, its only dtype) runs where ``ncps`` is installed (``pip install -e ".[compare]"``).
"""

import dataclasses

import keras
import numpy as np
import pytest
import tensorflow as tf

from derl_rnn.cells.ltc_synaptic import POSITIVE_WEIGHTS, RANGES, SynapticLTCCell
from derl_rnn.cells.make import make_cell
from tests.helpers import (
    assert_keras_file_round_trip,
    directional_derivatives,
    loss_and_grads,
    np_integrate,
    requires_extra,
)

N_IN, UNITS, BATCH, SEQ = 3, 4, 2, 3
SOLVERS = ("euler", "rk4", "semi_implicit", "dopri")
SLOW = pytest.mark.slow  # TFP's dopri eagerly, XLA compiles


# ---- an independent numpy model -------------------------------------------------------------


def sigmoid(v):
    return 1 / (1 + np.exp(-v))


def np_params(cell):
    """Every parameter of the equations by name, softplus applied where the variable is raw."""
    out = {}
    for v in cell.weights:
        name, value = v.name, v.numpy()
        if name.endswith("_raw"):
            name, value = name[: -len("_raw")], np.log1p(np.exp(value))
        out[name] = value
    return out


def np_currents(p, v, inputs):
    """(sum of g E, sum of g) over the leak, the recurrent and the sensory synapses, per neuron."""
    mapped = inputs * p["input_w"] + p["input_b"]
    g_rec = p["w"] * sigmoid(p["sigma"] * (v[:, :, None] - p["mu"]))  # (batch, from, to)
    g_sen = p["sensory_w"] * sigmoid(p["sensory_sigma"] * (mapped[:, :, None] - p["sensory_mu"]))
    ge = p["gleak"] * p["vleak"] + (g_rec * p["erev"]).sum(1) + (g_sen * p["sensory_erev"]).sum(1)
    return ge, p["gleak"] + g_rec.sum(1) + g_sen.sum(1)


def np_flow(p, v, inputs, eps=1e-8):
    ge, g = np_currents(p, v, inputs)
    return (ge - v * g) / (p["cm"] + eps)  # cm dv/dt = sum g (E - v)


def np_step(p, v, inputs, solver, unfolds=6, dt=1.0, eps=1e-8):
    """One env step: the same scheme, or fine rk4 as the exact solution (for dopri)."""

    def implicit(v, h):
        ge, g = np_currents(p, v, inputs)
        return (p["cm"] / h * v + ge) / (p["cm"] / h + g + eps)

    return np_integrate(lambda x: np_flow(p, x, inputs, eps), v, solver, unfolds, dt, implicit)


def build_cell(dtype="float64", seed=0, units=UNITS, positive="clip", **options):
    keras.utils.set_random_seed(seed)
    cell = make_cell("ltc_synaptic", units, **options)
    cell = type(cell).from_config({**cell.get_config(), "dtype": dtype, "positive": positive})
    cell.build((None, N_IN))
    return cell


def data(seed=1, dtype=np.float64, state_scale=0.3, units=UNITS):
    rng = np.random.default_rng(seed)
    seq, v0 = rng.normal(size=(BATCH, SEQ, N_IN)), state_scale * rng.normal(size=(BATCH, units))
    return seq.astype(dtype), v0.astype(dtype)


def with_options(cell, **changes):
    cell.options = dataclasses.replace(cell.options, **changes)
    return cell


def relative_error(a, b):
    num = np.sqrt(sum(np.sum((x.numpy() - y.numpy()) ** 2) for x, y in zip(a, b)))
    return num / np.sqrt(sum(np.sum(y.numpy() ** 2) for y in b))


# ---- forward ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "solver,positive",
    [(s, "clip") for s in SOLVERS if s != "dopri"]
    + [pytest.param("dopri", "clip", marks=SLOW), ("semi_implicit", "softplus"), ("rk4", "softplus")],
)
def test_forward_matches_numpy(solver, positive):
    """A 3-step sequence through keras.layers.RNN equals the numpy scheme step by step, output map included."""
    options = dict(rtol=1e-8, atol=1e-8) if solver == "dopri" else {}
    cell = build_cell(solver=solver, positive=positive, **options)
    rng = np.random.default_rng(5)  # move the affine maps off their identity start
    for var in (cell.input_w, cell.input_b, cell.output_w, cell.output_b):
        var.assign(var.numpy() + 0.3 * rng.normal(size=var.shape))
    seq, v0 = data()
    out = keras.layers.RNN(cell, return_sequences=True, dtype=cell.dtype_policy)(seq, initial_state=[v0]).numpy()
    p, v = np_params(cell), v0
    for t in range(SEQ):
        v = np_step(p, v, seq[:, t], solver)
        tol = dict(rtol=1e-5, atol=1e-6) if solver == "dopri" else dict(rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out[:, t], v * p["output_w"] + p["output_b"], **tol)


def test_initial_values_are_ncps_ranges():
    """Every parameter within ncps's range, spread over it; polarities +-1 with about 2/3 excitatory."""
    for positive in ("clip", "softplus"):
        keras.utils.set_random_seed(0)
        cell = SynapticLTCCell(32, positive=positive)
        cell.build((None, 8))
        p = np_params(cell)
        for name, (low, high) in RANGES.items():
            assert low - 1e-6 <= p[name].min() and p[name].max() <= high + 1e-6, name
            assert p[name].max() - p[name].min() > 0.5 * (high - low), name
        for name in ("erev", "sensory_erev"):
            assert set(np.unique(p[name])) == {-1.0, 1.0}
        assert 0.6 < np.mean(p["erev"] > 0) < 0.73
        np.testing.assert_array_equal(p["input_w"], 1.0)
        np.testing.assert_array_equal(p["output_b"], 0.0)


# ---- gradients --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "solver,grad",
    [
        ("rk4", "bptt"),
        pytest.param("rk4", "adjoint", marks=SLOW),  # the adjoint's backward solve: seconds
        ("euler", "bptt"),
        ("semi_implicit", "bptt"),
        pytest.param("dopri", "bptt", marks=SLOW),
    ],
)
def test_gradients_match_finite_differences(solver, grad):
    """Directional derivative along a random direction in (inputs, v0, every weight), float64.

    bptt is the gradient of the discretised map (FD accuracy); the adjoint that of the
    exact flow, off by O(h^4) for rk4: at 6 unfolds by 3e-4 here, since the synapses open up to a
    rate (gleak + sum g) / cm of several per unit time, so it runs 12. dopri runs one env step
    (TFP is slow eagerly)."""
    options = dict(rtol=1e-8, atol=1e-8) if solver == "dopri" else dict(unfolds=12 if grad == "adjoint" else 6)
    cell = build_cell(solver=solver, grad=grad, **options)
    seq, v0 = data()
    seq = seq[:, :1] if solver == "dopri" else seq
    analytic, numeric = directional_derivatives(loss_and_grads, cell, seq, v0)
    tol = 1e-6 if grad == "bptt" and solver != "dopri" else 1e-4
    assert abs(analytic - numeric) <= tol * abs(numeric), (analytic, numeric)


@pytest.mark.parametrize("solver", [pytest.param("rk4", marks=SLOW), pytest.param("dopri", marks=SLOW), "euler"])
def test_adjoint_matches_bptt(solver):
    """All gradients, adjoint vs bptt, from a zero state: rk4 (12 unfolds; 2.5e-4 at 6) and dopri
    to 1e-4, euler (first order) loosely."""
    options = dict(rtol=1e-8, atol=1e-8) if solver == "dopri" else dict(unfolds=12 if solver == "rk4" else 6)
    cell = build_cell(solver=solver, **options)
    seq, v0 = data(state_scale=0.0)
    seq = seq[:, :1] if solver == "dopri" else seq
    bptt = loss_and_grads(cell, seq, v0)[1]
    adjoint = loss_and_grads(with_options(cell, grad="adjoint"), seq, v0)[1]
    err = relative_error(adjoint, bptt)
    print(f"adjoint vs bptt, ltc_synaptic {solver}: relative error {err:.2e}")
    assert err <= (0.5 if solver == "euler" else 1e-4)


@pytest.mark.parametrize(
    "solver,grad,jit",
    [
        pytest.param("rk4", "adjoint", False, marks=SLOW),
        pytest.param("rk4", "adjoint", True, marks=SLOW),
        pytest.param("semi_implicit", "bptt", True, marks=SLOW),
    ],
)
def test_rnn_in_tf_function_and_jit(solver, grad, jit):
    """Gradient of keras.layers.RNN(cell) in tf.function (or XLA) equals eager, float32."""
    cell = build_cell(dtype="float32", solver=solver, grad=grad)
    seq, v0 = data(dtype=np.float32)
    eager = loss_and_grads(cell, seq, v0)[1]
    graph = tf.function(loss_and_grads, jit_compile=jit)(cell, seq, v0)[1]
    assert relative_error(graph, eager) < 1e-5


# ---- constraints, saving, validation -------------------------------------------------------------


@pytest.mark.parametrize("positive", ["clip", "softplus"])
def test_positive_parameters_stay_positive_through_training(positive):
    """A few large Adam steps that drive gleak, cm, w and w' down leave them >= 0 (clip: the
    optimizer applies the NonNeg constraints; softplus: > 0 by construction), and the step finite."""
    cell = build_cell(dtype="float32", solver="semi_implicit", positive=positive)
    seq, v0 = data(dtype=np.float32)
    rnn = keras.layers.RNN(cell, return_sequences=True)
    opt = keras.optimizers.Adam(learning_rate=0.5)
    for _ in range(5):
        with tf.GradientTape() as tape:
            out = rnn(seq, initial_state=[v0])
            loss = tf.reduce_sum(out) + sum(tf.reduce_sum(cell.param(n)) for n in POSITIVE_WEIGHTS)
        opt.apply(tape.gradient(loss, cell.trainable_variables), cell.trainable_variables)
    assert np.all(np.isfinite(out.numpy()))
    for name in POSITIVE_WEIGHTS:
        value = cell.param(name).numpy()
        assert value.min() >= 0.0, (name, value.min())
    if positive == "clip":
        assert (cell.param("w").numpy() == 0).any()  # the constraint did act


def test_semi_implicit_state_stays_within_the_reversal_potentials():
    """The fused step is a weighted mean of v, vleak and the E's (+-1): from zero the state stays in
    [-1, 1] over a long episode, at 64 units and with large random weights, where rk4 at 6 unfolds
    overflows already at 32 units and ncps's initial weights."""
    cell = build_cell(dtype="float32", units=64, solver="semi_implicit")
    rng = np.random.default_rng(6)
    for name in POSITIVE_WEIGHTS:
        var = getattr(cell, f"_{name}")
        var.assign(rng.uniform(0, 10, var.shape) * (rng.uniform(size=var.shape) < 0.7))
    cell._mu.assign(rng.normal(size=cell._mu.shape))
    v = np.zeros((BATCH, 64), np.float32)
    for _ in range(100):
        v = cell(5.0 * rng.normal(size=(BATCH, N_IN)).astype(np.float32), [v])[1][0].numpy()
        assert np.abs(v).max() <= 1.0 + 1e-5


def test_keras_file_round_trip(tmp_path):
    keras.utils.set_random_seed(0)
    wiring = dict(kind="autoncp", output_size=2, seed=4)
    cell = SynapticLTCCell(8, solver="semi_implicit", unfolds=3, positive="softplus", wiring=wiring)
    assert_keras_file_round_trip(cell, data(dtype=np.float32)[0], tmp_path)


@pytest.mark.parametrize("options,message", [(dict(positive="abs"), "positive"), (dict(epsilon=-1.0), "epsilon")])
def test_bad_values_raise(options, message):
    with pytest.raises(ValueError, match=message):
        SynapticLTCCell(UNITS, **options)


def test_policy_builds_from_the_command_line():
    """--policy ltc_synaptic makes an actor-critic whose cells are synaptic LTCs and can act."""
    from tests.helpers import trainer

    t = trainer("--policy", "ltc_synaptic", "--env", "CartPole-v1", "--num-envs", "1", "--units", "32")
    assert isinstance(t.policy.actor.cell, SynapticLTCCell)
    assert t.cfg.ode.solver == "auto" and t.policy.actor.cell.options.solver == "semi_implicit"


@pytest.mark.parametrize(
    "kind, options, solver, unfolds",
    [
        ("ltc_synaptic", {}, "semi_implicit", 6),  # ncps's step: rk4 overflows from about 16 units
        ("ltc_synaptic", {"grad": "adjoint"}, "rk4", 6),  # the fused step has no continuous adjoint
        ("ltc_synaptic", {"solver": "rk4"}, "rk4", 6),
        ("ltc", {}, "semi_implicit", 3),  # --unfolds left out: the ltc's auto solver takes 3
        ("ltc", {"unfolds": 5}, "semi_implicit", 5),
        ("ltc", {"solver": "rk4"}, "rk4", 6),
        ("ltc", {"grad": "adjoint"}, "rk4", 6),
        ("ltc_report", {}, "rk4", 6),
        ("ctrnn", {"grad": "adjoint"}, "rk4", 6),
    ],
)
def test_solver_auto_is_each_cells_own(kind, options, solver, unfolds):
    cell = make_cell(kind, UNITS, **options)
    assert (cell.options.solver, cell.options.unfolds) == (solver, unfolds)
    copy = keras.layers.deserialize(keras.layers.serialize(cell))  # an exported cell keeps what it ran
    assert (copy.options.solver, copy.options.unfolds) == (solver, unfolds)


# ---- against ncps.keras's LTC ------------------------------------------------------------------


WIRED = {  # our wiring arguments -> ncps's wiring of the same arguments
    "full": (dict(kind="full", output_dim=3, seed=5, self_connections=False), "FullyConnected(8, 3, 5, False)"),
    "random": (dict(kind="random", output_dim=3, sparsity_level=0.5, seed=7), "Random(8, 3, 0.5, 7)"),
    "ncp": (
        dict(
            kind="ncp",
            inter_neurons=3,
            command_neurons=3,
            motor_neurons=2,
            sensory_fanout=2,
            inter_fanout=2,
            recurrent_command_synapses=3,
            motor_fanin=2,
            seed=3,
        ),
        "NCP(3, 3, 2, 2, 2, 3, 2, seed=3)",
    ),
    "autoncp": (dict(kind="autoncp", output_size=2, sparsity_level=0.6, seed=9), "AutoNCP(8, 2, 0.6, 9)"),
}


def ncps_wiring(name):
    requires_extra("compare", "ncps")
    from ncps import wirings

    return eval(WIRED[name][1], vars(wirings))  # noqa: S307 - a literal of this file


@pytest.mark.parametrize("name", WIRED)
@pytest.mark.parametrize("n_in", [3, 7])
def test_wiring_equals_ncps(name, n_in):
    """The same arguments and seed give ncps's adjacency matrices, polarities included, and outputs."""
    from derl_rnn.cells.wiring import make_wiring

    theirs = ncps_wiring(name)
    theirs.build(n_in)
    ours = make_wiring(8, n_in, **WIRED[name][0])
    np.testing.assert_array_equal(ours.adjacency, theirs.adjacency_matrix)
    np.testing.assert_array_equal(ours.sensory, theirs.sensory_adjacency_matrix)
    assert ours.motor == theirs.output_dim


@pytest.mark.parametrize("positive", ["clip", "softplus"])
def test_masked_weights_stay_zero_through_training(positive):
    """An AutoNCP cell: absent synapses have zero weight (clip: the variable itself) and stay so
    through Adam steps, while present ones move; the outputs are the motor neurons."""
    keras.utils.set_random_seed(0)
    cell = SynapticLTCCell(8, solver="semi_implicit", positive=positive, wiring=WIRED["autoncp"][0])
    seq, v0 = data(dtype=np.float32)
    rnn = keras.layers.RNN(cell, return_sequences=True)
    rnn(seq)
    masks = {n: cell.masks[n[: -len("w")]] for n in ("w", "sensory_w")}
    assert 0 < masks["w"].mean() < 0.6 and cell.output_size == 2
    before = {n: cell.param(n).numpy() for n in masks}
    opt = keras.optimizers.Adam(learning_rate=0.05)
    for _ in range(3):
        with tf.GradientTape() as tape:
            out = rnn(seq)
            loss = tf.reduce_sum(tf.sin(3 * out))
        opt.apply(tape.gradient(loss, cell.trainable_variables), cell.trainable_variables)
    assert out.shape == (BATCH, SEQ, 2)
    for name, mask in masks.items():
        value = cell.param(name).numpy()
        assert np.all(value[mask == 0] == 0), name
        assert np.abs(value - before[name])[mask == 1].max() > 1e-3, name
        if positive == "clip":
            assert np.all(getattr(cell, f"_{name}").numpy()[mask == 0] == 0), name
    np.testing.assert_array_equal(cell._erev.numpy() == 0, masks["w"] == 0)


def ncps_twin(units=UNITS, unfolds=6, wiring=None):
    """An ncps.keras LTCCell (fully connected, or ``WIRED[wiring]``) and our cell with its weights
    copied, both float32."""
    ncps_keras = requires_extra("compare", "ncps.keras")
    from ncps.wirings import FullyConnected

    keras.utils.set_random_seed(3)
    theirs = ncps_keras.LTCCell(FullyConnected(units) if wiring is None else ncps_wiring(wiring), ode_unfolds=unfolds)
    theirs.build((None, N_IN))
    ours = build_cell(dtype="float32", units=units, solver="semi_implicit", unfolds=unfolds)
    if wiring is not None:
        keras.utils.set_random_seed(3)
        ours = SynapticLTCCell(units, solver="semi_implicit", unfolds=unfolds, wiring=WIRED[wiring][0])
        ours.build((None, N_IN))
    rng = np.random.default_rng(4)
    values = {v.name: v.numpy() for v in theirs.weights}
    for name in ("input_w", "input_b", "output_w", "output_b"):  # off their identity start
        values[name] = values[name] + 0.3 * rng.normal(size=values[name].shape).astype(np.float32)
    for v in theirs.weights:
        v.assign(values[v.name])
    assert {v.name for v in ours.weights} == set(values)
    for v in ours.weights:
        v.assign(values[v.name])
    return theirs, ours


@pytest.mark.parametrize("wiring", [None, "random", "autoncp"])
def test_matches_ncps_ltc_forward_and_gradients(wiring):
    """Same weights, same sequence: outputs and the gradients of every weight, inputs and state agree,
    fully connected and wired."""
    units = UNITS if wiring is None else 8
    theirs, ours = ncps_twin(units=units, wiring=wiring)
    seq, v0 = data(dtype=np.float32, units=units)
    results = []
    for cell in (theirs, ours):
        seq_t, v0_t = tf.constant(seq), tf.constant(v0)
        with tf.GradientTape() as tape:
            tape.watch([seq_t, v0_t])
            out = keras.layers.RNN(cell, return_sequences=True)(seq_t, initial_state=[v0_t])
            loss = tf.reduce_sum(tf.sin(out))
        named = sorted(cell.trainable_variables, key=lambda v: v.name)
        grads = tape.gradient(loss, [seq_t, v0_t, *named])
        results.append((out.numpy(), [g.numpy() for g in grads]))
    (out_t, grads_t), (out_o, grads_o) = results
    np.testing.assert_allclose(out_o, out_t, rtol=1e-5, atol=1e-6)
    for g_o, g_t in zip(grads_o, grads_t):
        np.testing.assert_allclose(g_o, g_t, rtol=1e-4, atol=1e-5)
