"""The report's failure-rate protocol (section 4.3): how often a trained policy drops the pole.

Per policy: ``runs`` simulations with different seeds, ``steps`` env steps each; every
termination is a failure, counted, after which the env resets and the run continues,
so one run can fail several times. Truncation (the time limit) resets without counting.
Where an episode ends by reaching its goal or by its own length (POPGym, MiniGrid), a
termination is no failure: the report's episodes line, the return of each episode that
ended, is the measure there.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the protocol's sizes and report are read without TensorFlow (evaluate --help)
    from derl_rnn.analysis.agent import Agent

RUNS, STEPS = 20, 128


@dataclasses.dataclass(frozen=True)
class FailureReport:
    """Failures of each run, the mean over runs of the reward summed over each run's steps
    (the reward the policy was trained on), and the returns of the episodes that ended."""

    failures: tuple[int, ...]
    mean_return: float
    episode_returns: tuple[float, ...] = ()

    @property
    def total(self) -> int:
        return sum(self.failures)

    def lines(self) -> list[str]:
        """Human-readable summary, as the evaluate command prints it."""
        per_run = " ".join(str(f) for f in self.failures)
        return [
            f"failures per run: {per_run}",
            f"total failures: {self.total} in {len(self.failures)} runs",
            f"mean return per run: {self.mean_return:.2f}",
            self.episodes_line(),
        ]

    def episodes_line(self) -> str:
        if not self.episode_returns:
            return "episodes ended: none within the runs' steps"
        mean = float(np.mean(self.episode_returns))
        return f"episodes ended: {len(self.episode_returns)}, mean episode return {mean:.2f}"


def failure_rate(agent: Agent, runs: int = RUNS, steps: int = STEPS, seed: int = 0) -> FailureReport:
    """Run the protocol with seeds ``seed, seed + 1, ...``; the agent decides deterministic or sampled."""
    from derl_rnn.analysis.agent import rollout

    env = agent.make_env()
    failures, returns, episodes = [], [], []
    try:
        for i in range(runs):
            rec = rollout(agent, env, steps, seed=seed + i)
            failures.append(int(rec["terminated"].sum()))
            returns.append(float(rec["reward"].sum()))
            episodes += episode_returns(rec["reward"], rec["terminated"] | rec["truncated"])
    finally:
        env.close()
    return FailureReport(tuple(failures), float(np.mean(returns)), tuple(episodes))


def episode_returns(reward: np.ndarray, ended: np.ndarray) -> list[float]:
    """The summed reward of each episode that ended within one run (the one cut by the run's end left out)."""
    ends = np.flatnonzero(ended)
    starts = np.concatenate([[0], ends[:-1] + 1])
    return [float(reward[a : b + 1].sum()) for a, b in zip(starts, ends)]
