"""Steps a vector env with the policy, recording each step's inner state as an extra observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import tensorflow as tf

from derl_rnn.data import Rollout
from derl_rnn.env_groups import EnvGroups, VecStep
from derl_rnn.envs import ObsNormalizer, RewardScaler
from derl_rnn.policy import ActorCritic


class Runner:
    """Collects (T, N) rollouts. The state going into an episode's first step is always zeros."""

    def __init__(
        self,
        envs: EnvGroups,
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
        self.obs = self.obs_norm(self.envs.reset(seed=seed), update=True)
        self.state = self.policy.initial_state(self.n)

    def act_and_step(self) -> tuple[list[np.ndarray], VecStep]:
        """One act call for every env, then each group of envs is sent its actions, so that groups
        in worker processes step at the same time. -> (action, logp, value, next state), the step."""
        out = [x.numpy() for x in self.act(self.obs, self.state)]
        env_action = out[0] if self.low is None else np.clip(out[0], self.low, self.high)
        for g, (lo, hi) in enumerate(self.envs.groups):
            self.envs.send(g, env_action[lo:hi])
        return out, VecStep.concat([self.envs.receive(g) for g in range(len(self.envs.groups))])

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
            (action, logp, value, next_state), stepped = self.act_and_step()
            term, trunc = stepped.terminated, stepped.truncated
            done = term | trunc
            final_value = np.zeros(self.n, np.float32)
            if done.any():
                ended = done & live
                returns, lengths = stepped.episode_return[ended], stepped.episode_length[ended]
                episodes += [(float(r), int(n)) for r, n in zip(returns, lengths)]
                if trunc.any() and self.policy.has_critic:
                    final_value = self.value(self.obs_norm(stepped.final_obs), next_state).numpy()
                    final_value = np.where(trunc, final_value, np.float32(0))
                next_state[done] = 0.0
            for k, v in zip(
                keys,
                (
                    self.obs,
                    self.state,
                    action,
                    logp,
                    value,
                    self.reward_scaler(stepped.reward, done),
                    term,
                    trunc,
                    final_value,
                    live,
                ),
            ):
                buf[k].append(v)
            counted += int(live.sum())
            live = live & ~done if one_episode_each else live
            self.obs, self.state = self.obs_norm(stepped.obs, update=True), next_state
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
