"""Steps a vector env with the policy, recording each step's inner state as an extra observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import tensorflow as tf

from derl_rnn.data import Rollout
from derl_rnn.envs import ObsNormalizer, RewardScaler
from derl_rnn.policy import ActorCritic


class Runner:
    """Collects (T, N) rollouts. The state going into an episode's first step is always zeros."""

    def __init__(
        self,
        envs: gym.vector.VectorEnv,
        policy: ActorCritic,
        obs_norm: ObsNormalizer,
        reward_scaler: RewardScaler,
        generator: tf.random.Generator,
        jit: bool = True,
    ):
        self.envs, self.policy = envs, policy
        self.obs_norm, self.reward_scaler = obs_norm, reward_scaler
        self.act = policy.make_act(generator, jit=jit)
        self.value = policy.make_value()
        self.n = envs.num_envs
        space = envs.single_action_space
        self.low, self.high = (space.low, space.high) if isinstance(space, gym.spaces.Box) else (None, None)

    def reset(self, seed: int | None = None) -> None:
        obs, _ = self.envs.reset(seed=seed)
        self.obs = self.obs_norm(obs, update=True)
        self.state = self.policy.initial_state(self.n)

    def collect(self, steps: int, one_episode_each: bool = False, budget: int | None = None) -> Rollout:
        """``steps`` vector steps; with ``one_episode_each`` envs whose first episode ended stop
        counting (their later steps are ``valid = False``) and the loop ends once all have. With a
        ``budget``, no more than that many valid steps: the envs past it sit the rest out, so that
        training ends on its total (all envs step together, so a budget cuts some of them short)."""
        keys = ("obs", "state", "action", "logp", "value", "reward", "terminated", "truncated", "final_value", "valid")
        buf: dict[str, list] = {k: [] for k in keys}
        episodes: list[tuple[float, int]] = []
        live, counted = np.ones(self.n, bool), 0
        for _ in range(steps):
            if budget is not None:
                live = live & (np.cumsum(live) <= budget - counted)
            if not live.any():
                break
            action, logp, value, next_state = self.act(self.obs, self.state)
            action, next_state = action.numpy(), next_state.numpy()
            env_action = action if self.low is None else np.clip(action, self.low, self.high)
            obs, reward, term, trunc, info = self.envs.step(env_action)
            done = term | trunc
            final_value = np.zeros(self.n, np.float32)
            if done.any():
                final = info["final_info"]
                ended = final["_episode"]
                stats = final["episode"]
                episodes += [(float(r), int(n)) for r, n in zip(stats["r"][ended & live], stats["l"][ended & live])]
                if trunc.any() and self.policy.has_critic:
                    final_obs = np.stack([o if t else np.zeros_like(obs[0]) for o, t in zip(info["final_obs"], trunc)])
                    final_value = self.value(self.obs_norm(final_obs), next_state).numpy()
                next_state[done] = 0.0
            for k, v in zip(
                keys,
                (
                    self.obs,
                    self.state,
                    action,
                    logp.numpy(),
                    value.numpy(),
                    self.reward_scaler(reward, done),
                    term,
                    trunc,
                    final_value,
                    live,
                ),
            ):
                buf[k].append(v)
            counted += int(live.sum())
            live = live & ~done if one_episode_each else live
            self.obs, self.state = self.obs_norm(obs, update=True), next_state
        last_value = (
            self.value(self.obs, self.state).numpy() if self.policy.has_critic else np.zeros(self.n, np.float32)
        )
        arrays = {k: np.stack(v) for k, v in buf.items()}
        bad = [k for k in ("action", "state", "value") if not np.isfinite(arrays[k]).all()]
        if bad or not np.isfinite(self.state).all():
            raise FloatingPointError(
                f"non-finite {', '.join(bad or ['state'])} while acting (the policy diverged in the rollout, "
                "before any update on it); no checkpoint was written after it"
            )
        return Rollout(**arrays, last_value=last_value, episodes=episodes)
