"""Learning curves over seeds, from progress.csv or, where a run has none, its TensorBoard events.

Runs of one setting are put on a common x grid (linear interpolation, only where
every seed has data) and drawn as the mean with a band from the lowest to the highest
seed, so settings compare by their spread and not by one lucky seed (and the band stays
within what the runs reached, e.g. never above a 1000-step episode).
"""

from __future__ import annotations

import glob
import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from derl_rnn.analysis.figures import save_figure
from derl_rnn.run_files.logger import PROGRESS, TENSORBOARD, read_rows


def read_curve(run_dir: str, y: str = "episode_length", x: str = "step") -> tuple[np.ndarray, np.ndarray]:
    """-> (x, y) of one run, points where y is NaN (no episode ended yet) dropped."""
    path = os.path.join(run_dir, PROGRESS)
    if os.path.isfile(path):
        rows = read_rows(path)
        if rows and (x not in rows[0] or y not in rows[0]):
            raise ValueError(f"{path} has no column {x if x not in rows[0] else y!r}; it has {', '.join(rows[0])}")
        xs, ys = (np.array([float(r[k]) for r in rows]) for k in (x, y))
    else:
        xs, ys = _from_tensorboard(os.path.join(run_dir, TENSORBOARD), x, y)
    keep = ~np.isnan(ys)
    return xs[keep], ys[keep]


def _from_tensorboard(tb_dir: str, x: str, y: str) -> tuple[np.ndarray, np.ndarray]:
    """Scalars logged with ``tf.summary.scalar`` are tensor events; a resumed run repeats steps in a
    later event file, and the later value wins."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.util.tensor_util import make_ndarray

    if not glob.glob(os.path.join(tb_dir, "events.out.tfevents.*")):
        raise ValueError(f"{os.path.dirname(tb_dir)!r} has neither {PROGRESS} nor TensorBoard events")
    events = EventAccumulator(tb_dir, size_guidance={"tensors": 0})
    events.Reload()
    series = {}
    for tag in {y, x} - {"step"}:
        if tag not in events.Tags()["tensors"]:
            raise ValueError(f"{tb_dir} has no scalar {tag!r}")
        latest = sorted(events.Tensors(tag), key=lambda e: e.wall_time)
        series[tag] = {e.step: float(make_ndarray(e.tensor_proto)) for e in latest}
    steps = sorted(series[y])
    xs = steps if x == "step" else [series[x][s] for s in steps]
    return np.array(xs, float), np.array([series[y][s] for s in steps])


def mean_band(
    curves: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 200
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """-> (grid, mean, lowest, highest across curves) over the x range every curve covers."""
    start = max(c[0][0] for c in curves)
    stop = min(c[0][-1] for c in curves)
    grid = np.linspace(start, stop, points) if stop > start else np.array([start])
    ys = np.stack([np.interp(grid, cx, cy) for cx, cy in curves])
    return grid, ys.mean(0), ys.min(0), ys.max(0)


def first_reach(x: np.ndarray, y: np.ndarray, threshold: float) -> float | None:
    """The first x where y >= threshold (convergence, e.g. mean episode length 950), else None."""
    hit = np.nonzero(y >= threshold)[0]
    return float(x[hit[0]]) if len(hit) else None


def plot_curves(
    groups: Mapping[str, Sequence[str]],
    path: str,
    y: str = "episode_length",
    x: str = "step",
    threshold: float | None = None,
    title: str = "",
) -> str:
    """One mean-and-band line per label of ``groups`` (label -> run folders) -> the PNG's path."""
    fig = Figure(figsize=(8, 5), layout="constrained")
    ax = fig.add_subplot()
    for label, run_dirs in groups.items():
        curves = [c for c in (read_curve(d, y, x) for d in run_dirs) if len(c[0])]
        if not curves:
            continue
        grid, mean, low, high = mean_band(curves)
        (line,) = ax.plot(grid, mean, label=f"{label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
        ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.25, lw=0)
    if threshold is not None:
        ax.axhline(threshold, color="k", ls=":", lw=1, label=f"{y.replace('_', ' ')} {threshold:g}")
    ax.set(
        xlabel="env steps" if x == "step" else x.replace("_", " "),
        ylabel=y.replace("_", " "),
        title=title or f"{y.replace('_', ' ')}: mean and range across seeds",
    )
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
