"""Numbers across seeds that survive review: the interquartile mean (IQM) with a 95% stratified-bootstrap
confidence interval, and performance profiles (Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice", through their library rliable).

With 3 to 5 seeds a mean follows one lucky or unlucky seed and a min-max band says little; the IQM
(the mean of the middle half of all runs) is robust to both, and its bootstrap interval says how far
it could move with other seeds. Scores are arrays of runs x tasks; the bootstrap resamples runs
within each task (the strata), so a task with more seeds does not stand for the others.

rliable is an optional extra (``pip install -e ".[stats]"``): ``available()`` says whether it is
installed, and the experiment tables show '-' in these columns without it.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Mapping, Sequence

import numpy as np

REPS = 2000  # bootstrap resamples, rliable's default for profiles (about 0.4 ms each on this machine)


def available() -> bool:
    """Whether rliable can be imported."""
    try:
        import rliable.library  # noqa: F401
    except ImportError:
        return False
    return True


def _runs_by_tasks(scores: np.ndarray | Sequence) -> np.ndarray:
    x = np.asarray(scores, float)
    return x[:, None] if x.ndim == 1 else x


@contextlib.contextmanager
def _numpy_seeded(seed: int) -> Iterator[None]:
    """numpy's global generator seeded for the block and restored after it: rliable's bootstrap
    draws its resamples from it (``np.random.choice``) whatever ``random_state`` it is given, so
    without this the same runs give another interval in each call."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def interval(
    scores: np.ndarray | Sequence, aggregate: str = "iqm", reps: int = REPS, seed: int = 0
) -> tuple[float, float, float]:
    """(the aggregate, lower, upper end of its 95% stratified-bootstrap interval) of ``scores``: runs
    x tasks, or one value per run of a single task; ``aggregate`` is rliable's "iqm" or "mean"."""
    from rliable import library, metrics

    function = {"iqm": metrics.aggregate_iqm, "mean": metrics.aggregate_mean}[aggregate]
    with warnings.catch_warnings(), _numpy_seeded(seed):  # arch warns of its future API when rliable seeds it
        warnings.simplefilter("ignore", FutureWarning)
        point, bounds = library.get_interval_estimates(
            {"x": _runs_by_tasks(scores)},
            lambda s: np.array([function(s)]),
            reps=reps,
            random_state=np.random.RandomState(seed),
        )
    return float(point["x"][0]), float(bounds["x"][0, 0]), float(bounds["x"][1, 0])


def iqm_ci(scores: np.ndarray | Sequence, reps: int = REPS, seed: int = 0) -> tuple[float, float, float]:
    """(IQM, lower, upper end of its 95% stratified-bootstrap interval) of ``scores``: runs x tasks,
    or one value per run of a single task."""
    return interval(scores, "iqm", reps, seed)


def format_ci(point: float, low: float, high: float, digits: int = 0) -> str:
    """'IQM [low, high]', rounded to ``digits`` decimals (0: whole numbers, for steps and lengths)."""
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def plot_performance_profile(
    scores: Mapping[str, np.ndarray],
    taus: np.ndarray,
    path: str,
    xlabel: str,
    title: str,
    reps: int = REPS,
    seed: int = 0,
) -> str:
    """For each label, the fraction of its runs (runs x tasks) scoring above tau, with its 95%
    stratified-bootstrap band -> the PNG's path."""
    from matplotlib.figure import Figure
    from rliable import library

    from derl_rnn.analysis.figures import save_figure

    with _numpy_seeded(seed):
        profiles, bands = library.create_performance_profile(
            {k: _runs_by_tasks(v) for k, v in scores.items()}, taus, reps=reps
        )
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for label in scores:
        (line,) = ax.plot(taus, profiles[label], label=label)
        ax.fill_between(taus, bands[label][0], bands[label][1], color=line.get_color(), alpha=0.2, lw=0)
    ax.set(xlabel=xlabel, ylabel="fraction of runs with score > tau", title=title, ylim=(0, 1.02))
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
