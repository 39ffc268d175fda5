"""The CfC cell: forward against numpy, gradients, saving, ncps, and a policy that trains.

Small sizes and float64 where accuracy is the point; runs in well under a minute on two cores.
"""

import keras
import numpy as np
import pytest
import tensorflow as tf

from derl_rnn.cells.cfc import MODES, CfCCell
from derl_rnn.cells.cfc_wired import LAYERS, WiredCfCCell
from derl_rnn.cells.make import make_cell
from derl_rnn.cells.wiring import make_wiring
from tests import helpers
from tests.helpers import requires_extra

N_IN, UNITS, BATCH, SEQ = 3, 4, 2, 3
SHAPES = [(0, None), (1, 5), (2, 3)]  # (backbone_layers, backbone_units)


def build(dtype="float64", seed=0, **kwargs):
    """A built cell whose weights are all N(0, 0.5), so zero-initialised biases count too."""
    keras.utils.set_random_seed(seed)
    cell = CfCCell(UNITS, dtype=dtype, **kwargs)
    cell.build((None, N_IN))
    rng = np.random.default_rng(seed)
    for v in cell.weights:
        v.assign(0.5 * rng.normal(size=v.shape))
    return cell


def data(seed=1, dtype=np.float64):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(BATCH, SEQ, N_IN)).astype(dtype), rng.normal(size=(BATCH, UNITS)).astype(dtype)


# ---- an independent numpy model ----------------------------------------------------------


def sigmoid(v):
    return 1 / (1 + np.exp(-v))


def np_step(cell, x, inputs, mask=None):
    """One CfC step in numpy from the paper's equations, reading the weights off the layer;
    ``mask`` (rows [inputs, x]) multiplies W1 and W2."""
    z = np.concatenate([inputs, x], axis=-1)
    for layer in cell.backbone:
        z = 1.7159 * np.tanh(0.666 * (z @ layer.kernel.numpy() + layer.bias.numpy()))
    k, b, n = cell.head_kernel.numpy(), cell.head_bias.numpy(), cell.units
    masks = [1.0 if mask is None else mask] * 2 + [1.0] * 2
    head = [z @ (k[:, i * n : (i + 1) * n] * masks[i]) + b[i * n : (i + 1) * n] for i in range(k.shape[1] // n)]
    t = cell.dt
    if cell.mode == "pure":
        a, w_tau = cell.amplitude.numpy(), cell.w_tau.numpy()
        return -a * np.exp(-t * (np.abs(w_tau) + np.abs(head[0]))) * head[0] + a
    ff1, ff2, t_a, t_b = np.tanh(head[0]), np.tanh(head[1]), head[2], head[3]
    gate = sigmoid(-t_a * t + t_b)
    return ff1 + gate * ff2 if cell.mode == "no_gate" else ff1 * (1 - gate) + gate * ff2


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("layers,width", SHAPES)
def test_forward_matches_numpy(mode, layers, width):
    """A 3-step sequence through keras.layers.RNN, and one direct step, equal numpy (dt = 0.7)."""
    cell = build(mode=mode, backbone_layers=layers, backbone_units=width, dt=0.7)
    assert cell.backbone_units == (width or UNITS) and len(cell.backbone) == layers
    seq, x0 = data()
    out = keras.layers.RNN(cell, return_sequences=True, dtype=cell.dtype_policy)(seq, initial_state=[x0]).numpy()
    x = x0
    for t in range(SEQ):
        x = np_step(cell, x, seq[:, t])
        np.testing.assert_allclose(out[:, t], x, rtol=1e-12, atol=1e-12)
    y, (new,) = cell(seq[:, 0], [x0])
    np.testing.assert_allclose(y.numpy(), np_step(cell, x0, seq[:, 0]), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(y.numpy(), new.numpy())


def test_heads_start_apart_each_a_glorot_layer_of_its_own():
    """ncps draws W1, W2, Wa and Wb one by one: they start different, each within glorot's bound."""
    keras.utils.set_random_seed(0)
    cell = CfCCell(UNITS, backbone_layers=0)
    cell.build((None, N_IN))
    heads = np.split(cell.head_kernel.numpy(), 4, axis=1)
    assert all(not np.allclose(a, b) for i, a in enumerate(heads) for b in heads[i + 1 :])
    assert all(np.abs(h).max() <= np.sqrt(6 / (N_IN + UNITS + UNITS)) for h in heads)


def test_dt_is_the_elapsed_time_of_the_gate():
    """At t_a = 0 the step does not depend on dt; otherwise it does."""
    seq, x0 = data()
    a, b = build(dt=1.0), build(dt=0.3)
    assert not np.allclose(a(seq[:, 0], [x0])[0].numpy(), b(seq[:, 0], [x0])[0].numpy())
    for cell in (a, b):
        k, bias = cell.head_kernel.numpy(), cell.head_bias.numpy()
        k[:, 2 * UNITS : 3 * UNITS], bias[2 * UNITS : 3 * UNITS] = 0, 0
        cell.head_kernel.assign(k)
        cell.head_bias.assign(bias)
    np.testing.assert_allclose(a(seq[:, 0], [x0])[0].numpy(), b(seq[:, 0], [x0])[0].numpy(), rtol=1e-14)


# ---- gradients ---------------------------------------------------------------------------


@pytest.mark.parametrize("mode,layers", [("default", 1), ("default", 0), ("no_gate", 2), ("pure", 1)])
def test_gradients_match_finite_differences(mode, layers):
    """Directional derivative along a random direction in (inputs, x0, weights), float64."""
    cell = build(mode=mode, backbone_layers=layers, dt=0.7)
    analytic, numeric = helpers.directional_derivatives(helpers.loss_and_grads, cell, *data())
    assert abs(analytic - numeric) <= 1e-7 * abs(numeric), (analytic, numeric)


# ---- saving, construction ------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_keras_file_round_trip(mode, tmp_path):
    """A model with RNN(CfCCell) saved to .keras loads with its config and gives identical outputs."""
    keras.utils.set_random_seed(0)
    cell = CfCCell(UNITS, dt=0.5, mode=mode, backbone_units=6, backbone_layers=2)
    model = keras.Sequential(
        [keras.Input((SEQ, N_IN)), keras.layers.RNN(cell, return_sequences=True), keras.layers.Dense(2)]
    )
    rng = np.random.default_rng(0)
    for v in model.weights:  # off the initial values, so a weight that failed to load would show
        v.assign(0.5 * rng.normal(size=v.shape))
    seq = data(dtype=np.float32)[0]
    model.save(tmp_path / "m.keras")
    loaded = keras.saving.load_model(tmp_path / "m.keras")
    assert isinstance(loaded.layers[0].cell, CfCCell)
    assert loaded.layers[0].cell.get_config() == cell.get_config()
    np.testing.assert_array_equal(loaded(seq).numpy(), model(seq).numpy())


def test_make_cell_passes_dt_and_ignores_the_solver_options():
    cell = make_cell("cfc", UNITS, solver="semi_implicit", unfolds=3, rtol=1e-5, dt=0.25)
    assert isinstance(cell, CfCCell) and cell.dt == 0.25
    assert not {"solver", "unfolds", "grad", "rtol", "atol"} & set(cell.get_config())
    assert (cell.backbone_layers, cell.backbone_units, cell.mode) == (1, UNITS, "default")
    assert make_cell("cfc", UNITS, grad="adjoint").dt == 1.0
    with pytest.raises(ValueError, match="adjoint"):  # still checked, as for gru and lstm
        make_cell("cfc", UNITS, solver="semi_implicit", grad="adjoint")
    with pytest.raises(ValueError, match="midpoint"):
        make_cell("cfc", UNITS, solver="midpoint")


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(units=0), "units"),
        (dict(units=2.5), "units"),
        (dict(dt=0.0), "dt"),
        (dict(dt="1"), "dt"),
        (dict(mode="minimal"), "minimal"),
        (dict(backbone_layers=-1), "backbone_layers"),
        (dict(backbone_units=0), "backbone_units"),
        (dict(solver="rk4"), "solver"),
    ],
)
def test_bad_values_raise(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        CfCCell(**{"units": UNITS, **kwargs})


# ---- ncps ----------------------------------------------------------------------------------


class NcpsKerasFlavour(CfCCell):
    """ncps.keras leaves ff1 and ff2 linear; everything else is the same cell."""

    ff_activation = staticmethod(lambda v: v)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("layers", [0, 1, 2])
def test_matches_ncps_with_copied_weights(mode, layers):
    """ncps.keras.CfCCell (lecun tanh backbone, no dropout, t = 1) with random weights, copied over.

    "pure" is the same in both; for "default" and "no_gate" ncps.keras has no tanh on
    ff1/ff2, so it is compared with NcpsKerasFlavour (the tanh itself is checked against
    numpy above).
    """
    requires_extra("compare", "ncps")
    from ncps.keras import CfCCell as NcpsCfCCell

    keras.utils.set_random_seed(0)
    theirs = NcpsCfCCell(
        UNITS, mode=mode, activation="lecun_tanh", backbone_units=5, backbone_layers=layers, backbone_dropout=0.0
    )
    theirs.build((None, N_IN))
    rng = np.random.default_rng(0)
    for v in theirs.weights:
        v.assign(0.5 * rng.normal(size=v.shape).astype(np.float32))
    ours = (CfCCell if mode == "pure" else NcpsKerasFlavour)(UNITS, mode=mode, backbone_units=5, backbone_layers=layers)
    ours.build((None, N_IN))
    dense = [layer for layer in theirs.backbone_fn.layers if isinstance(layer, keras.layers.Dense)] if layers else []
    for mine, their in zip(ours.backbone, dense, strict=True):
        mine.kernel.assign(their.kernel)
        mine.bias.assign(their.bias)
    if mode == "pure":
        ours.head_kernel.assign(theirs.ff1_kernel)
        ours.head_bias.assign(theirs.ff1_bias)
        ours.w_tau.assign(theirs.w_tau[0])
        ours.amplitude.assign(theirs.A[0])
    else:
        ours.head_kernel.assign(
            np.concatenate([theirs.ff1_kernel, theirs.ff2_kernel, theirs.time_a.kernel, theirs.time_b.kernel], axis=-1)
        )
        ours.head_bias.assign(
            np.concatenate([theirs.ff1_bias, theirs.ff2_bias, theirs.time_a.bias, theirs.time_b.bias])
        )
    seq, x0 = data(dtype=np.float32)
    seq = np.concatenate([seq, seq[:, ::-1]], axis=1)  # 6 steps
    a = keras.layers.RNN(ours, return_sequences=True)(seq, initial_state=[x0]).numpy()
    b = keras.layers.RNN(theirs, return_sequences=True)(seq, initial_state=[x0]).numpy()
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)


# ---- wired ---------------------------------------------------------------------------------

WIRED = {  # ncps's wirings of 8 neurons: one layer of every neuron, and inter -> command -> motor
    "full": (dict(kind="full", output_dim=3, seed=5), "FullyConnected(8, 3, 5)"),
    "autoncp": (dict(kind="autoncp", output_size=2, sparsity_level=0.6, seed=9), "AutoNCP(8, 2, 0.6, 9)"),
}


def build_wired(wiring, mode="default", dtype="float64", seed=0):
    keras.utils.set_random_seed(seed)
    cell = WiredCfCCell(8, WIRED[wiring][0], dt=0.7, mode=mode, dtype=dtype)
    cell.build((None, N_IN))
    rng = np.random.default_rng(seed)
    for v in cell.weights:
        v.assign(0.5 * rng.normal(size=v.shape))
    return cell


def np_wired_step(cell, x, inputs):
    """One step of the wired cell in numpy: each layer a masked CfC fed by the layer before."""
    wiring = make_wiring(8, N_IN, **cell.wiring)
    layers = [wiring.groups[g] for g in LAYERS] if wiring.groups else [list(range(8))]
    new, feed, before = np.zeros_like(x), inputs, None
    for layer, neurons in zip(cell.cells, layers):
        synapses = wiring.sensory[:, neurons] if before is None else wiring.adjacency[np.ix_(before, neurons)]
        mask = np.concatenate([np.abs(synapses), np.ones((len(neurons), len(neurons)))])
        feed = new[:, neurons] = np_step(layer, x[:, neurons], feed, mask)
        before = neurons
    return new


@pytest.mark.parametrize("mode", ["default", "pure"])
@pytest.mark.parametrize("wiring", WIRED)
def test_wired_forward_matches_numpy(wiring, mode):
    """A 3-step sequence through keras.layers.RNN equals numpy; the outputs are the motor neurons."""
    cell = build_wired(wiring, mode)
    seq, _ = data()
    x0 = np.random.default_rng(2).normal(size=(BATCH, 8))
    rnn = keras.layers.RNN(cell, return_sequences=True, return_state=True, dtype=cell.dtype_policy)
    out, state = rnn(seq, initial_state=[x0])
    x = x0
    for t in range(SEQ):
        x = np_wired_step(cell, x, seq[:, t])
        np.testing.assert_allclose(out.numpy()[:, t], x[:, : cell.output_size], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(state.numpy(), x, rtol=1e-10, atol=1e-12)
    assert cell.output_size == {"full": 3, "autoncp": 2}[wiring]


def test_wired_masked_weights_stay_zero_through_training():
    """Absent synapses start at zero weight in W1 and W2 and stay so through Adam steps, while the
    present ones, and the unmasked time heads, move."""
    keras.utils.set_random_seed(0)
    cell = WiredCfCCell(8, WIRED["autoncp"][0])
    rnn = keras.layers.RNN(cell, return_sequences=True)
    seq, _ = data(dtype=np.float32)
    rnn(seq)
    before = [layer.head_kernel.numpy() for layer in cell.cells]
    opt = keras.optimizers.Adam(learning_rate=0.05)
    for _ in range(3):
        with tf.GradientTape() as tape:
            loss = tf.reduce_sum(tf.sin(3 * rnn(seq)))
        opt.apply(tape.gradient(loss, cell.trainable_variables), cell.trainable_variables)
    assert 0 < np.mean([(layer.head_mask == 0).mean() for layer in cell.cells]) < 0.5
    for layer, start in zip(cell.cells, before):
        kernel, mask = layer.head_kernel.numpy(), layer.head_mask
        assert np.all(kernel[mask == 0] == 0) and np.all(start[mask == 0] == 0)
        assert np.abs(kernel - start)[mask == 1].min() > 0


@pytest.mark.parametrize("mode", ["default", "pure"])
@pytest.mark.parametrize("wiring", WIRED)
def test_wired_matches_ncps_with_copied_weights(wiring, mode, monkeypatch):
    """ncps.keras.WiredCfCCell of the same wiring with random weights, copied over: the same outputs
    and states (ours hold each neuron at its index, theirs layer by layer). ncps.keras masks W1 and
    W2 by the signed polarity, ours by its size: the copy carries the sign."""
    ncps_keras = requires_extra("compare", "ncps.keras")
    from ncps import wirings

    monkeypatch.setattr(CfCCell, "ff_activation", staticmethod(lambda v: v))  # as NcpsKerasFlavour
    keras.utils.set_random_seed(0)
    theirs = ncps_keras.WiredCfCCell(eval(WIRED[wiring][1], vars(wirings)), mode=mode)  # noqa: S307 - a literal
    theirs.build((None, N_IN))
    ours = WiredCfCCell(8, WIRED[wiring][0], mode=mode)
    ours.build((None, N_IN))
    rng = np.random.default_rng(0)
    for mine, their in zip(ours.cells, theirs._cfc_layers, strict=True):
        for v in their.weights:
            v.assign(0.5 * rng.normal(size=v.shape).astype(np.float32))
        sign = their.sparsity_mask.numpy()
        heads = [their.ff1_kernel * sign] + ([] if mode == "pure" else [their.ff2_kernel * sign])
        biases = [their.ff1_bias] + ([] if mode == "pure" else [their.ff2_bias])
        if mode == "pure":
            mine.w_tau.assign(their.w_tau[0])
            mine.amplitude.assign(their.A[0])
        else:
            heads += [their.time_a.kernel, their.time_b.kernel]
            biases += [their.time_a.bias, their.time_b.bias]
        mine.head_kernel.assign(np.concatenate(heads, axis=-1))
        mine.head_bias.assign(np.concatenate(biases))
    seq, _ = data(dtype=np.float32)
    x0 = np.random.default_rng(2).normal(size=(BATCH, 8)).astype(np.float32)
    layer_order = np.concatenate(ours.neurons)
    a, a_state = keras.layers.RNN(ours, return_sequences=True, return_state=True)(seq, initial_state=[x0])
    b, b_state = keras.layers.RNN(theirs, return_sequences=True, return_state=True)(
        seq, initial_state=[x0[:, layer_order]]
    )
    np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(a_state.numpy()[:, layer_order], b_state.numpy(), rtol=1e-5, atol=1e-5)


# ---- a policy ------------------------------------------------------------------------------


@pytest.mark.slow
def test_cfc_policy_acts_replays_its_sequences_and_trains():
    """--policy cfc: the training pass over sequences reproduces what was acted, and a PPO update
    (XLA-compiled, L = 4) moves every weight and stays finite."""

    t = helpers.trainer(
        "--env",
        "CartPole-v1",
        "--policy",
        "cfc",
        "--units",
        "8",
        "--num-envs",
        "3",
        "--seq-len",
        "4",
        "--epochs",
        "1",
        "--minibatches",
        "2",
    )
    assert isinstance(t.policy.actor.cell, CfCCell) and t.policy.state_size == 16
    helpers.assert_sequences_replay_the_rollout(t)
    batch = t.alg.prepare(t.runner.collect(40))
    before = [v.numpy() for v in t.policy.trainable_variables]
    metrics = t.alg.update(batch, 0.0, t.rng)
    assert all(np.isfinite(float(v)) for v in metrics.values())
    assert all(not np.array_equal(b, v.numpy()) for b, v in zip(before, t.policy.trainable_variables))
