"""The loop: collect a rollout, cut it into sequences, update, log, checkpoint; resume from a run folder."""
from __future__ import annotations

import collections
import json
import os
from types import SimpleNamespace

import keras
import numpy as np
import tensorflow as tf

from derl_rnn import checkpoint
from derl_rnn.algs.ppo import PPO
from derl_rnn.algs.reinforce import Reinforce
from derl_rnn.envs import ObsNormalizer, RewardScaler, make_vec_env, parse_mask
from derl_rnn.logger import Logger
from derl_rnn.policy import build_policy
from derl_rnn.runner import Runner

ALGORITHMS = {"ppo": PPO, "reinforce": Reinforce}


class Trainer:
    def __init__(self, cfg: SimpleNamespace, run_dir: str):
        self.cfg, self.run_dir = cfg, run_dir
        keras.utils.set_random_seed(cfg.seed)
        self.envs = make_vec_env(cfg.env, cfg.num_envs, cfg.asynchronous, mask_obs=parse_mask(cfg.mask_obs),
                                 reward=cfg.reward, control_penalty=cfg.control_penalty)
        self.policy = build_policy(cfg, self.envs.single_observation_space, self.envs.single_action_space)
        self.alg = ALGORITHMS[cfg.alg](self.policy, cfg)
        self.obs_norm = ObsNormalizer(self.envs.single_observation_space.shape, enabled=cfg.norm_obs)
        self.reward_scaler = RewardScaler(cfg.num_envs, cfg.gamma, enabled=cfg.norm_reward)
        self.generator = tf.random.Generator.from_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.runner = Runner(self.envs, self.policy, self.obs_norm, self.reward_scaler, self.generator,
                             jit=cfg.jit)
        self.step = self.update = 0
        self.recent = collections.deque(maxlen=20)  # last 20 episodes: (return, length)

    def save(self) -> None:
        info = {"step": self.step, "update": self.update, "rng": self.rng.bit_generator.state,
                "recent": list(self.recent)}
        arrays = {"obs_norm": self.obs_norm.state(), "reward_scaler": self.reward_scaler.state(),
                  "generator": {"state": self.generator.state.numpy()}}
        checkpoint.save(self.run_dir, self.policy, self.alg.optimizer, info, arrays)

    def restore(self) -> None:
        info, arrays = checkpoint.load(self.run_dir, self.policy, self.alg.optimizer)
        self.step, self.update = info["step"], info["update"]
        self.rng.bit_generator.state = info["rng"]
        self.recent.extend(tuple(e) for e in info["recent"])
        self.obs_norm.load(arrays["obs_norm"])
        self.reward_scaler.load(arrays["reward_scaler"])
        self.generator.reset(arrays["generator"]["state"])

    def iterate(self) -> tuple[dict, list]:
        """One update: collect, cut into sequences, update. -> (metrics, episodes that ended)."""
        cfg = self.cfg
        if self.alg.collects_episodes and self.update > 0:
            self.runner.reset()
        left = -(-(cfg.total_steps - self.step) // cfg.num_envs)  # end at the requested count
        rollout = self.runner.collect(min(cfg.steps_per_env, left), self.alg.collects_episodes)
        metrics = self.alg.update(self.alg.prepare(rollout), self.step / cfg.total_steps, self.rng)
        self.step += int(rollout["valid"].sum())
        self.update += 1
        ended, self.runner.episodes = self.runner.episodes, []
        self.recent.extend(ended)
        return metrics, ended

    def train(self, resume: bool = False) -> None:
        cfg = self.cfg
        if resume:
            self.restore()
        title = f"{cfg.alg} {cfg.policy} {cfg.env}"
        logger = Logger(self.run_dir, cfg.total_steps, title, resume_step=self.step if resume else None)
        # a resumed run starts fresh episodes, seeded by where it stopped
        self.runner.reset(seed=cfg.seed + 1_000_003 * self.update)
        try:
            while self.step < cfg.total_steps:
                metrics, ended = self.iterate()
                ret, length = (np.mean(self.recent, axis=0) if self.recent else (np.nan, np.nan))
                logger.log(self.step, {"update": self.update, "episode_return": float(ret),
                                       "episode_length": float(length), "episodes": len(ended), **metrics})
                if self.update % cfg.save_every == 0 or self.step >= cfg.total_steps:
                    self.save()
        finally:
            logger.close()
            self.envs.close()


def write_config(cfg: SimpleNamespace, run_dir: str) -> None:
    with open(os.path.join(run_dir, checkpoint.CONFIG), "w") as f:
        json.dump(vars(cfg), f, indent=2, sort_keys=True)
