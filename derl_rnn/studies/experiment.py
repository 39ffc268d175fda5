"""What the scripts in experiments/ share: their command line, the report's settings, sizes, tables.

Every experiment runs end to end with its defaults (the study as published); ``--quick``
shrinks it to a few minutes on 2 cores, and ``--tiny`` to a smoke test of well under a
minute (fewer runs, a few thousand steps, Euler with one sub-step for the ODE cells)
that only shows the pipeline works. Each size writes to its own root folder, so a
quick run never resumes a full one.
"""

from __future__ import annotations

import argparse
import csv
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

from derl_rnn.analysis import stats
from derl_rnn.analysis.curves import first_reach, read_curve
from derl_rnn.cli import Parser, positive_int
from derl_rnn.config import OdeOptions, PPOConfig, with_preset
from derl_rnn.studies.launcher import add_launch_flags, launch, launch_options
from derl_rnn.studies.runs import INTERRUPTED, RunSpec

if TYPE_CHECKING:
    from derl_rnn.analysis.failures import FailureReport

T = TypeVar("T")
K = TypeVar("K")

# The report's PPO settings on the MuJoCo cart-pole; the rest are derl_rnn's PPO defaults
# (2048-step rollouts, 10 epochs x 32 minibatches, clip 0.2, Adam eps 1e-5, lr annealed to 0).
REPORT_PPO = "cartpole-report"  # the report's PPO settings and reward, a preset (derl_rnn/presets/cartpole.py)
# the smoke-test size: tiny rollouts, a cheap ODE step and no XLA (whose compile would be most of a
# tiny run's time), so a run starts and trains in seconds
TINY_PPO: dict[str, Any] = dict(
    num_envs=2, steps_per_env=64, epochs=2, minibatches=2, ode=OdeOptions(solver="euler", unfolds=1), jit=False
)
CONVERGED_LENGTH = 950.0  # the mean episode length (of 1000 at most) that counts as solved
IQM_COLUMNS = ("IQM steps to 950 [95% CI]", "IQM final mean length [95% CI]")
# the two LTCs that figs. 13 and 14 compare: the package's (centred, GRU critic) and the report's
LTCS = {"ltc": "LTC", "ltc_report": "report's LTC"}


def parser(doc: str, seeds: bool = True) -> argparse.ArgumentParser:
    """The shared flags (``--seeds`` where the script trains several seeds); a script adds its own."""
    p = Parser(doc=doc)
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a few minutes: fewer runs and steps")
    size.add_argument("--tiny", action="store_true", help="a smoke test of under a minute")
    p.add_argument("--root", default="", help="folder of the runs and figures ('' = runs/<script>[-quick|-tiny])")
    add_launch_flags(p)
    if seeds:
        p.add_argument("--seeds", type=positive_int, default=3, help="seeds per setting (--quick, --tiny: fewer)")
    return p


def names(allowed: Iterable[str]) -> Callable[[str], list[str]]:
    """An argparse type: comma-separated names, each one of ``allowed``."""
    allowed = tuple(allowed)

    def parse(text: str) -> list[str]:
        given = [n for n in text.split(",") if n]
        bad = [n for n in given if n not in allowed]
        if bad or not given:
            raise argparse.ArgumentTypeError(f"{(bad or [''])[0]!r} is unknown; choose from {', '.join(allowed)}")
        return given

    return parse


def add_ltcs_flag(p: argparse.ArgumentParser) -> None:
    """``--ltcs``: which of ``LTCS`` a figure trains (default both)."""
    p.add_argument(
        "--ltcs", type=names(LTCS), default=list(LTCS), help=f"LTC kinds, comma-separated: {', '.join(LTCS)}"
    )


def positive_ints(text: str) -> tuple[int, ...]:
    """An argparse type: comma-separated positive integers (neuron counts)."""
    return tuple(positive_int(n) for n in text.split(","))


def size(args: argparse.Namespace) -> str:
    return "tiny" if args.tiny else "quick" if args.quick else "full"


def pick(args: argparse.Namespace, full: T, quick: T, tiny: T) -> T:
    """The value for this size."""
    return {"full": full, "quick": quick, "tiny": tiny}[size(args)]


def root(args: argparse.Namespace, script: str) -> str:
    """The experiment's folder: runs/<script name> with the size as a suffix, unless --root says."""
    if args.root:
        return args.root
    name = os.path.splitext(os.path.basename(script))[0]
    return os.path.join("runs", name + ("" if size(args) == "full" else f"-{size(args)}"))


def ppo_run(args: argparse.Namespace, name: str, preset: str = "", **fields: Any) -> RunSpec:
    """A PPO run of these ``PPOConfig`` fields, from ``preset`` if given (tiny: at the smoke-test size)."""
    fields = {**fields, **(TINY_PPO if args.tiny else {})}
    return RunSpec(name, with_preset(preset, **fields) if preset else PPOConfig(**fields))


def cartpole_run(
    args: argparse.Namespace, name: str, policy: str, units: int, steps: int, seed: int, **extra: Any
) -> RunSpec:
    """A PPO run on the report's cart-pole task with its settings (tiny: the smoke-test size)."""
    return ppo_run(args, name, REPORT_PPO, policy=policy, units=units, total_steps=steps, seed=seed, **extra)


def _succeeded(statuses: dict[str, int]) -> list[str]:
    """Names of the runs that trained to the end; prints the ones that did not."""
    for name, code in statuses.items():
        if code != 0:
            print(f"warning: run {name} exited with {code}; it is left out of the figures")
    return [name for name, code in statuses.items() if code == 0]


def train_groups(args: argparse.Namespace, root: str, specs: Mapping[K, Sequence[RunSpec]]) -> dict[K, list[str]]:
    """Launch every run of every group (label -> runs, e.g. the seeds of one setting) ->
    label -> folders of the runs that trained to the end."""
    try:
        statuses = launch([spec for group in specs.values() for spec in group], root, **launch_options(args))
    except KeyboardInterrupt:  # the launcher has said where the study stands
        raise SystemExit(INTERRUPTED) from None
    done = set(_succeeded(statuses))
    return {label: [os.path.join(root, s.name) for s in group if s.name in done] for label, group in specs.items()}


def evaluate_runs(run_dirs: Sequence[str], runs: int, steps: int) -> list[FailureReport]:
    """The failure protocol on each run, deterministic actions."""
    from derl_rnn.analysis.agent import Agent  # TensorFlow, for the evaluation alone
    from derl_rnn.analysis.failures import failure_rate

    return [failure_rate(Agent.load(d), runs, steps) for d in run_dirs]


def write_table(path: str, header: Sequence[str], rows: Sequence[Sequence]) -> str:
    """Write a CSV and print it as aligned columns -> the CSV's path."""
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([header, *rows])
    text = [[str(c) for c in header]] + [["-" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in text) for i in range(len(header))]
    for r in text:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)))
    return path


def seed_results(run_dirs: Sequence[str]) -> tuple[list[float | None], list[float]]:
    """Per run: (env steps to a mean episode length of 950, None where never; the final mean length)."""
    curves = [read_curve(d) for d in run_dirs]
    return [first_reach(x, y, CONVERGED_LENGTH) for x, y in curves], [float(y[-1]) for _, y in curves]


def seed_cells(run_dirs: Sequence[str]) -> tuple[tuple[str, str, str, str], list[float | None], list[float]]:
    """A table's per-seed cells (seeds that reached 950, the steps each first did, the best and the
    final mean length of each), and ``seed_results`` for the IQMs."""
    reached, finals = seed_results(run_dirs)
    join = " / ".join
    cells = (
        f"{sum(r is not None for r in reached)}/{len(run_dirs)}",
        join("-" if r is None else str(int(r)) for r in reached),
        join(f"{read_curve(d)[1].max():.0f}" for d in run_dirs),
        join(f"{f:.0f}" for f in finals),
    )
    return cells, reached, finals


def iqm_cells(
    args: argparse.Namespace, reached: Sequence[float | None], finals: Sequence[float], budget: int
) -> tuple[str | None, str | None]:
    """The ``IQM_COLUMNS`` across seeds (a seed that never reached 950 counts as the budget, the least
    it would have needed) -> None, None without rliable, which ``stats_note`` then explains."""
    if not stats.available():
        return None, None
    reps = pick(args, stats.REPS, stats.REPS, 100)  # --tiny: a smoke test of the pipeline
    steps = [budget if r is None else r for r in reached]
    return tuple(stats.format_ci(*stats.iqm_ci(v, reps=reps)) for v in (steps, finals))


def stats_note() -> None:
    """Says why the IQM columns are empty, when they are."""
    if not stats.available():
        print('note: the IQM columns need rliable: pip install -e ".[stats]"')
