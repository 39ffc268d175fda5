"""One gymnasium env as a backend steps it (``make_base_env``) and as the policy sees it (``make_env``).

The user's wrappers (``--env-wrappers``) come first, around ``gym.make``'s env: with them it is
the env the run trains on; then a Dict or Tuple observation is flattened (``envs.wrappers``).
The training reward, the masked entries and the extra parts (``--obs-extras``) are the training's
view of it, applied to a vector of such envs by ``envs.pipeline`` and to one env by ``make_env``
for evaluation. Vector envs reset in SAME_STEP mode: every step's action is a real action, and
the final observation of an ended episode comes in ``info["final_obs"]``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from derl_rnn.config import REWARDS
from derl_rnn.data.spaces import action_kind, obs_parts
from derl_rnn.envs.ids import check_env_id
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.envs.user_wrappers import apply_wrappers
from derl_rnn.envs.wrappers import CartpoleReportReward, Extras, FlatObs, PreviousActionReward


def observation_mask(dim: int, mask_obs: Sequence[int]) -> np.ndarray:
    """(dim,) ones with zeros at ``mask_obs``: the observation times it is what the policy sees."""
    bad = [i for i in mask_obs if not 0 <= i < dim]
    if bad:
        raise ValueError(f"--mask-obs index {bad[0]} is outside the observation (size {dim})")
    keep = np.ones(dim, dtype=np.float32)
    keep[list(mask_obs)] = 0.0
    return keep


def check_flat_options(space: gym.Space, mask_obs: Sequence[int], drop_obs: Sequence[str]) -> None:
    """``--mask-obs`` hides entries of a 1-d Box; ``--drop-obs`` leaves out parts of a Dict or Tuple."""
    structured = isinstance(space, (gym.spaces.Dict, gym.spaces.Tuple))
    if mask_obs and not (isinstance(space, gym.spaces.Box) and len(space.shape) == 1):
        raise ValueError(
            f"--mask-obs hides entries of a 1-d Box observation; this env observes {space}"
            + (": leave parts out with --drop-obs" if structured else "")
        )
    if drop_obs and not structured:
        raise ValueError(f"--drop-obs names parts of a Dict or Tuple observation; this env observes {space}")


def make_base_env(spec: EnvSpec, render_mode: str | None = None) -> gym.Env:
    """The env as a backend steps it: ``gym.make``'s with the user's wrappers, a Dict or Tuple
    observation flattened. Raises ValueError with a one-line message for bad ids or options, and for
    spaces no policy can take, so that a run refuses them before it writes anything."""
    kwargs = {**spec.kwargs, **({"render_mode": render_mode} if render_mode else {})}
    try:
        env = gym.make(spec.id, **kwargs)
    except (gym.error.Error, ModuleNotFoundError, ImportError) as e:
        check_env_id(spec.id)  # names the package that registers the id, where one is installed
        raise ValueError(
            f"unknown env {spec.id!r} ({e}); give a gymnasium id such as InvertedPendulum-v5 or 'module:EnvName-v0'"
        ) from None
    except TypeError as e:  # the env's constructor refused an argument
        raise ValueError(f"--env-kwargs '{json.dumps(spec.kwargs)}' do not fit {spec.id!r}: {e}") from None
    env = apply_wrappers(env, spec.wrappers, spec.id)
    if spec.reward not in REWARDS:
        raise ValueError(f"unknown reward {spec.reward!r}; choose from {', '.join(REWARDS)}")
    check_flat_options(env.observation_space, spec.mask_obs, spec.drop_obs)
    if isinstance(env.observation_space, (gym.spaces.Dict, gym.spaces.Tuple)):
        env = FlatObs(env, spec.drop_obs)
    action_kind(env.action_space)
    training_space(env.observation_space, env.action_space, spec)
    return env


def training_space(space: gym.Space, action_space: gym.Space, spec: EnvSpec) -> gym.Space:
    """The observation space the policy sees of a base env's ``space``: with ``--obs-extras``, the
    previous action and reward beside it; anything no policy can encode is refused."""
    if spec.mask_obs:
        observation_mask(space.shape[0], spec.mask_obs)
    if spec.obs_extras:
        space = Extras(space, action_space).observation_space
    obs_parts(space)
    return space


def make_env(spec: EnvSpec, render_mode: str | None = None) -> gym.Env:
    """One env as the policy sees it, for evaluation."""
    return training_view(make_base_env(spec, render_mode), spec)


def training_view(env: gym.Env, spec: EnvSpec) -> gym.Env:
    """A base env with the training reward, the masked entries and the extras, by the functions the
    training's ``envs.pipeline`` applies to a vector of them."""
    if spec.reward == "cartpole-report":
        env = CartpoleReportReward(env, spec.control_penalty)
    if spec.mask_obs:
        keep = observation_mask(env.observation_space.shape[0], spec.mask_obs)
        env = gym.wrappers.TransformObservation(env, lambda o: o * keep, env.observation_space)
    if spec.obs_extras:
        env = PreviousActionReward(env)
    return env


def sync_vec_env(spec: EnvSpec, num_envs: int) -> gym.vector.VectorEnv:
    """Gymnasium's own vector env of ``num_envs`` envs as the policy sees them, each with its episode
    statistics (``RecordEpisodeStatistics`` around the base env: the env's own return, whatever
    reward it trains on), auto-reset on the same step: what the backends and the pipeline are
    checked against (``tests/test_envs.py``)."""
    make: Callable[[], gym.Env] = lambda: training_view(gym.wrappers.RecordEpisodeStatistics(make_base_env(spec)), spec)
    return gym.vector.SyncVectorEnv([make] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
