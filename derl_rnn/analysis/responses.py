"""Each neuron's response over the pole plane, for several inner-state values (report fig. 11).

Column i is neuron i of the actor; row k starts every actor neuron at ``levels[k]``
(the critic's state at 0) and shows, over (alpha, alpha_dot), either the neuron's
state after one env step (``next``) or how far the step moved it (``flow``: next
minus start). Rows that differ show the neuron uses its recurrent connections;
columns that only follow alpha show the angle dominates, as the report found.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from derl_rnn.analysis.agent import Agent
from derl_rnn.analysis.figures import POLE, Plane, need_inner_state, save_figure

LEVELS = (-1.0, -0.5, 0.0, 0.5, 1.0)
QUANTITIES = ("next", "flow")


def neuron_responses(
    agent: Agent, levels: Sequence[float] = LEVELS, plane: Plane = POLE, points: int = 21, quantity: str = "next"
) -> np.ndarray:
    """-> responses (len(levels), actor neurons, points, points); rows of the grid = y of ``plane``."""
    need_inner_state(agent, "a neuron response grid")
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity {quantity!r} is unknown; choose from {', '.join(QUANTITIES)}")
    mesh_x, _, obs = plane.grid(agent.policy.obs_dim, points)
    out = []
    for level in levels:
        state = np.zeros((len(obs), agent.policy.state_size), np.float32)
        state[:, : agent.actor_size] = level
        _, _, next_state = agent.probe(obs, state)
        response = next_state[:, : agent.actor_size] - (level if quantity == "flow" else 0.0)
        out.append(response.T.reshape(agent.actor_size, *mesh_x.shape))
    return np.stack(out)


def plot_responses(
    agent: Agent,
    path: str,
    levels: Sequence[float] = LEVELS,
    plane: Plane = POLE,
    points: int = 21,
    quantity: str = "next",
    max_neurons: int = 8,
) -> str:
    """The grid of responses (rows = levels, columns = the first ``max_neurons`` neurons) -> PNG path."""
    responses = neuron_responses(agent, levels, plane, points, quantity)[:, :max_neurons]
    rows, cols = responses.shape[:2]
    limit = float(np.max(np.abs(responses))) or 1.0  # one symmetric scale: panels compare
    fig = Figure(figsize=(2.8 * cols + 1, 2.4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    for r, level in enumerate(levels):
        for c in range(cols):
            ax = axes[r, c]
            image = ax.imshow(
                responses[r, c],
                origin="lower",
                extent=plane.extent,
                aspect="auto",
                cmap="coolwarm",
                vmin=-limit,
                vmax=limit,
            )
            if r == 0:
                ax.set_title(f"neuron {c + 1}")
            if c == 0:
                ax.set_ylabel(f"start x = {level:g}\n{plane.labels[1]}")
            if r == rows - 1:
                ax.set_xlabel(plane.labels[0])
    fig.colorbar(image, ax=axes, label=f"x_i {'after one step' if quantity == 'next' else 'change in one step'}")
    labels = ", ".join(plane.labels)
    fig.suptitle(f"{agent.cfg.policy} {agent.cfg.units} units: neuron responses over ({labels})")
    return save_figure(fig, path)
