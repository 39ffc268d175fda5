"""Observations, actions and every neuron's state along one evaluation episode (report fig. 8).

Top: the raw observation entries; middle: the action the env received; bottom: a
heat map with one row per actor neuron, coloured along time by its state x_i.
Oscillations in the top rows that the neurons track show what the cell encodes.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from derl_rnn.analysis.agent import Agent, rollout
from derl_rnn.analysis.figures import need_inner_state, obs_names, save_figure


def record_episode(agent: Agent, steps: int = 500, seed: int = 0) -> dict[str, np.ndarray]:
    """One episode (up to ``steps`` env steps) -> rollout arrays, the state cut to the actor's part."""
    env = agent.make_env()
    try:
        rec = rollout(agent, env, steps, seed=seed, until_end=True)
    finally:
        env.close()
    rec["state"] = rec["state"][:, : agent.actor_size]
    return rec


def plot_activations(agent: Agent, path: str, steps: int = 500, seed: int = 0) -> str:
    """The three panels for one episode from ``env.reset(seed=seed)`` -> the PNG's path."""
    need_inner_state(agent, "an activation plot")
    rec = record_episode(agent, steps, seed)
    obs, action, state = rec["obs"], rec["action"], rec["state"]
    names = obs_names(agent)
    t = np.arange(len(obs))
    fig = Figure(figsize=(10, 6 + 0.25 * state.shape[1]), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1, max(2, state.shape[1] / 4)]})
    for i, name in enumerate(names):
        axes[0].plot(t, obs[:, i], label=name, lw=1)
    axes[0].legend(loc="upper right", ncol=len(names), fontsize="small")
    axes[0].set(ylabel="observation")
    for i in range(action.shape[1]):
        axes[1].plot(t, action[:, i], lw=1, color="k")
    axes[1].set(ylabel="action")
    limit = float(np.max(np.abs(state))) or 1.0
    image = axes[2].imshow(
        state.T,
        aspect="auto",
        cmap="coolwarm",
        vmin=-limit,
        vmax=limit,
        interpolation="nearest",
        extent=(-0.5, len(t) - 0.5, state.shape[1] + 0.5, 0.5),
    )
    axes[2].set(ylabel="neuron", xlabel="env step")
    # beside all three panels, so they keep one time axis
    fig.colorbar(image, ax=list(axes), label="neuron state x_i", location="right", shrink=0.6, pad=0.01)
    ended = "terminated" if rec["terminated"][-1] else "truncated" if rec["truncated"][-1] else "still running"
    fig.suptitle(f"{agent.cfg.policy} {agent.cfg.units} units: one episode of {len(t)} steps ({ended})")
    return save_figure(fig, path)
