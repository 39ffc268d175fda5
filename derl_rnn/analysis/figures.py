"""What every plot shares: the observation planes it sweeps, colour maps, and headless saving.

Figures are bare ``matplotlib.figure.Figure`` objects (never pyplot), so drawing
needs no display and no global backend state; ``savefig`` renders with Agg.
"""

from __future__ import annotations

import dataclasses
import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

if TYPE_CHECKING:  # the curves and tables save figures without TensorFlow
    from derl_rnn.analysis.agent import Agent


@dataclasses.dataclass(frozen=True)
class Plane:
    """Two observation entries swept over a grid; every other entry is held at 0."""

    index: tuple[int, int]  # (position, its velocity): the vector's horizontal and vertical axes
    labels: tuple[str, str]
    extent: tuple[float, float, float, float]  # x min, x max, y min, y max

    def grid(self, obs_dim: int, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> (X, Y) meshes (points, points) and the raw observations (points^2, obs_dim)."""
        xs = np.linspace(self.extent[0], self.extent[1], points)
        ys = np.linspace(self.extent[2], self.extent[3], points)
        mesh_x, mesh_y = np.meshgrid(xs, ys)
        obs = np.zeros((mesh_x.size, obs_dim), np.float32)
        obs[:, self.index[0]], obs[:, self.index[1]] = mesh_x.ravel(), mesh_y.ravel()
        return mesh_x, mesh_y, obs


# InvertedPendulum-v5 observes [x, alpha, x_dot, alpha_dot]; it fails at |alpha| > 0.2 and the
# cart's rail spans x in [-1, 1]
POLE = Plane((1, 3), ("alpha (rad)", "alpha_dot (rad/s)"), (-0.2, 0.2, -1.0, 1.0))
CART = Plane((0, 2), ("x (m)", "x_dot (m/s)"), (-1.0, 1.0, -1.0, 1.0))


def obs_names(agent: Agent) -> tuple[str, ...]:
    """Names of the observation entries, for legends and input labels."""
    if agent.cfg.env.startswith("InvertedPendulum"):
        return ("x", "alpha", "x_dot", "alpha_dot")
    return tuple(f"o{i}" for i in range(agent.policy.obs_dim))


def fixed_state(agent: Agent, state: np.ndarray | float, batch: int) -> np.ndarray:
    """The inner state every grid point starts from: a scalar for every entry, or a full vector."""
    size = agent.policy.state_size
    vector = (
        np.broadcast_to(np.asarray(state, np.float32), (size,))
        if np.ndim(state) == 0
        else np.asarray(state, np.float32)
    )
    if vector.shape != (size,):
        raise ValueError(f"the inner state has {size} entries (actor then critic), got shape {vector.shape}")
    return np.tile(vector, (batch, 1))


def need_inner_state(agent: Agent, what: str) -> None:
    """A clear error for plots of neurons asked of a policy without any."""
    if agent.actor_size == 0:
        raise ValueError(f"{what} needs a recurrent policy; {agent.cfg.policy!r} has no inner state")


def colour_map(
    fig: Figure,
    ax: Axes,
    values: np.ndarray,
    extent,
    label: str,
    cmap: str = "viridis",
    limits: tuple[float, float] | None = None,
) -> None:
    """``values`` (rows = y from bottom, columns = x) as an image over ``extent``, with a colour bar."""
    image = ax.imshow(
        values,
        origin="lower",
        extent=extent,
        aspect="auto",
        cmap=cmap,
        **({"vmin": limits[0], "vmax": limits[1]} if limits else {}),
    )
    fig.colorbar(image, ax=ax, label=label)


def save_figure(fig: Figure, path: str) -> str:
    """Write ``fig`` as PNG at ``path`` (folders made as needed) -> ``path``."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path
