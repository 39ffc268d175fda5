"""The drawing of a trained cell (report fig. 9): inputs -> neurons -> motor outputs.

Inputs (the observation entries) on the left, the actor's neurons on a circle in the
middle, the policy's outputs (the action means, through ``pi_head``, the report's
W_out) on the right. Every connection is drawn with width and colour by its weight
relative to the strongest of its kind (W_in, W_rec, W_out), so each kind reads on its
own scale; connections under ``min_weight`` of that are left out to keep 32-neuron
cells legible. Neurons are coloured by their time constant tau, which only the
continuous-time cells with a leak (LTC, CT-RNN, the synaptic LTC: cm / gleak) have (a
wired CfC's are grey). A synaptic LTC's synapse is drawn with its weight w signed by its
reversal potential (excitatory +, inhibitory -), a wired CfC's by its W1; the neurons of
an ncp wiring stand in columns by group (inter, command, motor) instead of on a circle.
"""

from __future__ import annotations

import numpy as np
from matplotlib import cm, colors
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrowPatch

from derl_rnn.analysis.agent import Agent
from derl_rnn.analysis.figures import obs_names, save_figure
from derl_rnn.cells.cfc_wired import LAYERS, WiredCfCCell
from derl_rnn.cells.ltc_synaptic import SynapticLTCCell
from derl_rnn.cells.wiring import make_wiring

WEIGHT_CMAP = cm.coolwarm
TAU_CMAP = cm.viridis


GROUP_COLUMNS = {"inter": 1.2, "command": 2.2, "motor": 3.2}  # x of a wired cell's neuron groups


def cell_weights(agent: Agent) -> dict[str, np.ndarray]:
    """-> w_in (inputs, N), w_rec (N from, N to), w_out (N, outputs), tau (N,; None for a CfC) of the
    actor's cell, and its wiring's groups (group -> neuron indices; empty but for an ncp wiring)."""
    cell = getattr(agent.policy.actor, "cell", None)
    if agent.policy.pi_body:
        raise ValueError(
            f"the cell drawing reads the policy head's weights on the neurons; --head-units "
            f"{agent.cfg.head_units} puts layers between them"
        )
    if isinstance(cell, SynapticLTCCell):
        signed = lambda p: (cell.param(p + "w") * np.sign(cell.param(p + "erev"))).numpy()  # noqa: E731
        groups = {} if cell.wiring is None else make_wiring(cell.units, len(cell.input_w.numpy()), **cell.wiring).groups
        tau = (cell.param("cm") / cell.param("gleak")).numpy()
        return {
            "w_in": signed("sensory_"),
            "w_rec": signed(""),
            "w_out": _motor_out(agent, cell.units),
            "tau": tau,
            "groups": groups,
        }
    if isinstance(cell, WiredCfCCell):
        return _wired_cfc_weights(agent, cell)
    if cell is None or not hasattr(cell, "tau"):
        raise ValueError(
            "the cell drawing needs a cell with time constants (an ltc or the ctrnn) or a wiring (cfc); "
            f"policy {agent.cfg.policy!r} has neither"
        )
    wiring = getattr(cell, "wiring", None)  # a wired LTC: W_in and W_rec already hold 0 where it has no synapse
    return {
        "w_in": cell.w_in.numpy(),
        "w_rec": cell.w_rec.numpy(),
        "w_out": _motor_out(agent, cell.units),
        "tau": cell.tau.numpy(),
        "groups": {} if wiring is None else make_wiring(cell.units, cell.w_in.shape[0], **wiring).groups,
    }


def _motor_out(agent: Agent, units: int) -> np.ndarray:
    """(units, outputs): the policy head's weights on the motor neurons (the state's first entries), 0 elsewhere."""
    head = agent.policy.pi_head.kernel.numpy()
    w_out = np.zeros((units, head.shape[1]), head.dtype)
    w_out[: len(head)] = head
    return w_out


def _wired_cfc_weights(agent: Agent, cell: WiredCfCCell) -> dict[str, np.ndarray]:
    """A wired CfC's synapses drawn by W1, the head its state takes while the time gate is closed."""
    first = cell.cells[0]
    w_in = np.zeros((first.head_kernel.shape[0] - first.units, cell.units), np.float32)
    w_rec = np.zeros((cell.units, cell.units), np.float32)
    before = None  # the layer whose neurons feed this one (None: the inputs)
    for layer, neurons in zip(cell.cells, cell.neurons):
        w1 = (layer.head_kernel.numpy() * layer.head_mask)[:, : layer.units]  # rows: [inputs, own neurons]
        feed = w1[: -layer.units]
        if before is None:
            w_in[:, neurons] = feed
        else:
            w_rec[np.ix_(before, neurons)] = feed
        w_rec[np.ix_(neurons, neurons)] = w1[-layer.units :]
        before = neurons
    groups = dict(zip(LAYERS, cell.neurons)) if len(cell.neurons) > 1 else {}
    return {"w_in": w_in, "w_rec": w_rec, "w_out": _motor_out(agent, cell.units), "tau": None, "groups": groups}


def _edge(ax, start, end, weight: float, width: float, rad: float = 0.0) -> None:
    """``weight`` relative to the strongest of its kind, in [-1, 1]; ``width`` the line width of 1."""
    ax.add_patch(
        FancyArrowPatch(
            start,
            end,
            arrowstyle="-|>",
            mutation_scale=8,
            shrinkA=8,
            shrinkB=8,
            connectionstyle=f"arc3,rad={rad}",
            lw=width * (0.1 + abs(weight)),
            color=WEIGHT_CMAP(0.5 + 0.5 * weight),
            alpha=0.8,
            zorder=1,
        )
    )


def _column(count: int, x: float) -> np.ndarray:
    return np.stack([np.full(count, x), np.linspace(1, -1, count) if count > 1 else np.zeros(1)], 1)


def draw_cell(agent: Agent, path: str, min_weight: float | None = None) -> str:
    """Draw the actor's cell -> the PNG's path; ``min_weight`` defaults to 0.05, or 0.3 above
    8 neurons. Raises ValueError for cells with neither time constants nor a wiring."""
    w = cell_weights(agent)
    n_in, n = w["w_in"].shape
    n_out = w["w_out"].shape[1]
    min_weight = min_weight if min_weight is not None else 0.05 if n <= 8 else 0.3
    width = 3.0 * min(1.0, 8 / n)  # thinner lines where there are many
    node = min(0.09, 2.5 / n)
    angles = np.pi / 2 - 2 * np.pi * np.arange(n) / n
    neurons = np.stack([2.0 + np.cos(angles), np.sin(angles)], 1)
    for group, members in w["groups"].items():  # a wired cell: its groups in columns
        neurons[list(members)] = _column(len(members), GROUP_COLUMNS[group])
    inputs, outputs = _column(n_in, 0.0), _column(n_out, 4.0)
    fig = Figure(figsize=(9, 6), layout="constrained")
    ax = fig.add_subplot()
    for name, (src, dst) in {
        "w_in": (inputs, neurons),
        "w_rec": (neurons, neurons),
        "w_out": (neurons, outputs),
    }.items():
        weights = w[name]
        relative = weights / (float(np.max(np.abs(weights))) or 1.0)
        for i, j in zip(*np.nonzero(np.abs(relative) >= min_weight)):
            if name == "w_rec" and i == j:  # self-connection: a ring around the neuron
                ax.add_patch(
                    Circle(
                        neurons[i],
                        1.5 * node,
                        fill=False,
                        lw=width * (0.1 + abs(relative[i, j])),
                        color=WEIGHT_CMAP(0.5 + 0.5 * relative[i, j]),
                        zorder=1,
                    )
                )
            else:
                _edge(ax, src[i], dst[j], relative[i, j], width, rad=0.25 if name == "w_rec" else 0.0)
    tau = w["tau"]
    if tau is not None:
        low, high = float(tau.min()), float(tau.max())
        tau_norm = colors.Normalize(*((low, high) if high - low > 1e-3 * high else (0.9 * low, 1.1 * high)))
        fig.colorbar(cm.ScalarMappable(tau_norm, TAU_CMAP), ax=ax, label="time constant tau", shrink=0.6)
    for i, pos in enumerate(neurons):
        ax.add_patch(Circle(pos, node, color="0.45" if tau is None else TAU_CMAP(tau_norm(tau[i])), ec="k", zorder=3))
        ax.annotate(str(i + 1), pos, ha="center", va="center", fontsize=7 if n <= 16 else 5, color="w", zorder=4)
    for pos, name in zip(inputs, obs_names(agent)):
        ax.add_patch(Circle(pos, 0.07, color="0.6", zorder=3))
        ax.annotate(name, pos - (0.12, 0), ha="right", va="center")
    for k, pos in enumerate(outputs):
        ax.add_patch(Circle(pos, 0.07, color="0.3", zorder=3))
        ax.annotate(f"u{k}" if n_out > 1 else "u", pos + (0.12, 0), ha="left", va="center")
    fig.colorbar(
        cm.ScalarMappable(colors.Normalize(-1, 1), WEIGHT_CMAP),
        ax=ax,
        shrink=0.6,
        label="weight / strongest of its kind",
    )
    ax.set(xlim=(-0.6, 4.6), ylim=(-1.2, 1.2), aspect="equal")
    ax.set_axis_off()
    ax.set_title(f"{agent.cfg.policy} cell, {n} neurons: inputs -> neurons -> motor outputs")
    return save_figure(fig, path)
