"""The loop: collect a rollout, cut it into sequences, update, log, checkpoint; resume from a run folder."""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import sys
import time

import keras
import numpy as np
import tensorflow as tf

from derl_rnn import checkpoint
from derl_rnn.algs.ppo import PPO
from derl_rnn.algs.reinforce import Reinforce
from derl_rnn.config import TrainConfig
from derl_rnn.envs import ObsNormalizer, RewardScaler, make_vec_env, parse_mask
from derl_rnn.logger import Logger
from derl_rnn.policy import build_policy
from derl_rnn.runner import Runner

ALGORITHMS = {"ppo": PPO, "reinforce": Reinforce}


class Trainer:
    def __init__(self, cfg: TrainConfig, run_dir: str):
        self.cfg, self.run_dir = cfg, run_dir
        keras.utils.set_random_seed(cfg.seed)
        self.envs = make_vec_env(
            cfg.env,
            cfg.num_envs,
            cfg.asynchronous,
            mask_obs=parse_mask(cfg.mask_obs),
            reward=cfg.reward,
            control_penalty=cfg.control_penalty,
        )
        self.policy = build_policy(cfg, self.envs.single_observation_space, self.envs.single_action_space)
        self.alg = ALGORITHMS[cfg.alg](self.policy, cfg)
        self.obs_norm = ObsNormalizer(self.envs.single_observation_space.shape, enabled=cfg.norm_obs)
        self.reward_scaler = RewardScaler(cfg.num_envs, cfg.gamma, enabled=cfg.norm_reward)
        self.generator = tf.random.Generator.from_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.runner = Runner(self.envs, self.policy, self.obs_norm, self.reward_scaler, self.generator, jit=cfg.jit)
        self.step = self.update = 0
        self.recent = collections.deque(maxlen=20)  # last 20 episodes: (return, length)

    def save(self) -> None:
        info = {
            "step": self.step,
            "update": self.update,
            "rng": self.rng.bit_generator.state,
            "recent": list(self.recent),
        }
        arrays = {
            "obs_norm": self.obs_norm.state(),
            "reward_scaler": self.reward_scaler.state(),
            "generator": {"state": self.generator.state.numpy()},
        }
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
        self.step += rollout.steps
        self.update += 1
        self.recent.extend(rollout.episodes)
        return metrics, rollout.episodes

    def train(self, resume: bool = False) -> None:
        """Train to ``cfg.total_steps``, from the run folder's checkpoint with ``resume``."""
        cfg = self.cfg
        os.makedirs(self.run_dir, exist_ok=True)
        write_config(cfg, self.run_dir)
        print(
            f"run folder: {self.run_dir}  (tensorboard --logdir {os.path.dirname(self.run_dir) or '.'})",
            file=sys.stderr,
        )
        if resume:
            self.restore()
        title = f"{cfg.alg} {cfg.policy} {cfg.env}"
        logger = Logger(self.run_dir, cfg.total_steps, title, resume_step=self.step if resume else None)
        # a resumed run starts fresh episodes, seeded by where it stopped
        self.runner.reset(seed=cfg.seed + 1_000_003 * self.update)
        try:
            while self.step < cfg.total_steps:
                metrics, ended = self.iterate()
                ret, length = np.mean(self.recent, axis=0) if self.recent else (np.nan, np.nan)
                logger.log(
                    self.step,
                    {
                        "update": self.update,
                        "episode_return": float(ret),
                        "episode_length": float(length),
                        "episodes": len(ended),
                        **metrics,
                    },
                )
                if self.update % cfg.save_every == 0 or self.step >= cfg.total_steps:
                    self.save()
        finally:
            logger.close()
            self.envs.close()


def write_config(cfg: TrainConfig, run_dir: str) -> None:
    with open(os.path.join(run_dir, checkpoint.CONFIG), "w") as f:
        json.dump(cfg.to_dict(), f, indent=2)


def new_run_dir(cfg: TrainConfig) -> str:
    """``cfg.logdir/cfg.run_name`` (by default env-alg-policy-sSEED-time); refuses an existing run."""
    name = (
        cfg.run_name
        or f"{cfg.env.replace(':', '_')}-{cfg.alg}-{cfg.policy}-s{cfg.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    run_dir = os.path.join(cfg.logdir, name)
    if os.path.exists(os.path.join(run_dir, checkpoint.CONFIG)):
        raise ValueError(f"run folder {run_dir!r} already exists; use --resume {run_dir} or another --run-name")
    return run_dir


def train(cfg: TrainConfig, resume: str = "") -> str:
    """Train the run ``cfg`` describes (or continue the run folder ``resume``, with ``cfg.total_steps``)
    -> its run folder. The Python twin of ``python -m derl_rnn.run``; raises ValueError on bad input."""
    if resume:
        cfg = dataclasses.replace(checkpoint.read_config(resume), total_steps=cfg.total_steps)
    run_dir = resume or new_run_dir(cfg)
    Trainer(cfg, run_dir).train(resume=bool(resume))
    return run_dir
