"""Frames and an animated GIF of one episode, where the machine can render MuJoCo offscreen.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported: ``egl``
(headless GPU or Mesa), ``osmesa`` (software) or ``glfw`` (a display). Where none
works, ``render_episode`` raises ``RenderError`` with a one-line reason instead of
a traceback, so callers can skip rendering and carry on.
"""

from __future__ import annotations

import os

import matplotlib.image
from matplotlib import animation
from matplotlib.figure import Figure

from derl_rnn.analysis.agent import Agent, rollout


class RenderError(RuntimeError):
    """Rendering is not available here; the message says why in one line."""


def render_episode(agent: Agent, out_dir: str, steps: int = 128, seed: int = 0, fps: int = 25) -> list[str]:
    """Write ``frame_0000.png``... and ``episode.gif`` of ``steps`` env steps to ``out_dir``;
    -> the paths written."""
    try:
        env = agent.make_env(render_mode="rgb_array")
        try:
            rec = rollout(agent, env, steps, seed=seed, frames=True)
        finally:
            env.close()
    except Exception as e:  # GL backends fail in many ways (AttributeError, FatalError, ImportError)
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise RenderError(
            f"rendering is not available here ({type(e).__name__}: {reason}); "
            f"try MUJOCO_GL=egl or MUJOCO_GL=osmesa (now {os.environ.get('MUJOCO_GL', 'unset')})"
        ) from None
    frames = rec["frame"]
    if frames.ndim != 4:
        raise RenderError(f"env {agent.cfg.env!r} returned no rgb frames")
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for i, frame in enumerate(frames):
        paths.append(os.path.join(out_dir, f"frame_{i:04d}.png"))
        matplotlib.image.imsave(paths[-1], frame)
    paths.append(_gif(frames, os.path.join(out_dir, "episode.gif"), fps))
    return paths


def _gif(frames, path: str, fps: int) -> str:
    height, width = frames.shape[1:3]
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    image = ax.imshow(frames[0])

    def show(i):
        image.set_data(frames[i])
        return [image]

    animation.FuncAnimation(fig, show, frames=len(frames), blit=True).save(path, writer=animation.PillowWriter(fps=fps))
    return path
