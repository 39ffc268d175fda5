"""Phase and value portraits of a policy (report figs. 10 and 12).

Over a grid of the pole plane (alpha, alpha_dot; x = x_dot = 0) and of the cart plane
(x, x_dot; alpha = alpha_dot = 0), from one fixed inner state (0 by default, as in
the report, which disregards self-connections):

- top, the phase portrait: at each point an arrow (velocity, action): the horizontal
  part is how the position moves, the vertical part the force u the policy applies,
  each scaled by its grid extent and the action bound so both read alike; under it,
  u as a colour map.
  A sink at the origin of the pole plane is a policy that balances the pole.
- bottom, the value portrait: the critic's value, which is where the policy "expects"
  to fail (negative with the report's reward) or to keep collecting reward.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from derl_rnn.analysis.agent import Agent
from derl_rnn.analysis.figures import CART, POLE, Plane, colour_map, fixed_state, save_figure


def plane_response(
    agent: Agent, plane: Plane, points: int = 21, state: np.ndarray | float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """-> (X, Y, first action entry, value), each (points, points), from the raw observations of ``plane``."""
    mesh_x, mesh_y, obs = plane.grid(agent.policy.obs_dim, points)
    action, value, _ = agent.probe(obs, fixed_state(agent, state, len(obs)))
    return mesh_x, mesh_y, action[:, 0].reshape(mesh_x.shape), value.reshape(mesh_x.shape)


def plot_portraits(
    agent: Agent,
    path: str,
    state: np.ndarray | float = 0.0,
    points: int = 21,
    planes: tuple[Plane, ...] = (POLE, CART),
    title: str = "",
) -> str:
    """Phase portraits (top row) and value portraits (bottom row) of each plane -> the PNG's path."""
    fig = Figure(figsize=(5.5 * len(planes), 9), layout="constrained")
    axes = fig.subplots(2, len(planes), squeeze=False)
    bound = _action_bound(agent)
    for col, plane in enumerate(planes):
        mesh_x, mesh_y, action, value = plane_response(agent, plane, points, state)
        x0, x1, y0, y1 = plane.extent
        ax = axes[0, col]
        colour_map(fig, ax, action, plane.extent, "action u", cmap="coolwarm", limits=(-bound, bound))
        # components in units of the grid extent and the action bound, so both read alike
        ax.quiver(
            mesh_x,
            mesh_y,
            mesh_y / max(abs(y0), abs(y1)),
            action / bound,
            angles="uv",
            pivot="mid",
            color="k",
            scale=1.5 * len(mesh_x),
            width=0.004,
        )
        ax.set(
            xlim=(x0, x1),
            ylim=(y0, y1),
            xlabel=plane.labels[0],
            ylabel=plane.labels[1],
            title="phase portrait: arrows (velocity, u), colour u",
        )
        ax = axes[1, col]
        colour_map(fig, ax, value, plane.extent, "value V")
        if value.min() < 0 < value.max():  # where the critic starts to expect failure
            ax.contour(mesh_x, mesh_y, value, levels=[0.0], colors="white", linewidths=1)
        ax.set(xlabel=plane.labels[0], ylabel=plane.labels[1], title="value portrait")
    fig.suptitle(
        title
        or f"{agent.cfg.policy} {agent.cfg.units} units: portraits, inner state "
        f"{'0' if np.ndim(state) == 0 and state == 0 else 'given'}"
    )
    return save_figure(fig, path)


def _action_bound(agent: Agent) -> float:
    space = agent.action_space
    if agent.policy.discrete:
        return float(max(space.n - 1, 1))
    return float(np.max(np.abs(np.concatenate([space.low, space.high]))))
