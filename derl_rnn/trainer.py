"""The loop: collect a rollout, cut it into sequences, update, log, checkpoint; resume from a run folder.

Its variants (``derl_rnn.trainers``) subclass it: the overlapped update (``--overlap``) and the warm
session of ``derl_rnn.train``, which reuses what an earlier run of the same settings compiled."""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from typing import TypeVar

import gymnasium as gym
import keras
import numpy as np
import tensorflow as tf

from derl_rnn.algs.algorithm import Algorithm
from derl_rnn.algs.ppo import PPO
from derl_rnn.algs.reinforce import Reinforce
from derl_rnn.cells.wiring import with_defaults
from derl_rnn.config import TrainConfig
from derl_rnn.data.batches import Rollout
from derl_rnn.data.spaces import action_size
from derl_rnn.envs.normalizers import ObsNormalizer, RewardScaler
from derl_rnn.envs.pipeline import make_training_envs
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.policy import ActorCritic, build_policy
from derl_rnn.run_files import checkpoint, run_folder
from derl_rnn.run_files.logger import PROGRESS, TENSORBOARD, Logger, discard_logs, read_rows
from derl_rnn.runner import Runner, check_memory
from derl_rnn.system.cpu import use_cores, use_threads
from derl_rnn.system.files import remove_temporaries
from derl_rnn.system.stop_signals import StopOnInterrupt

ALGORITHMS = {"ppo": PPO, "reinforce": Reinforce}
T = TypeVar("T")
# the wired cells' results (experiments/RESULTS.md, "A wired policy on the cart-pole"): a user who wires the ltc is told
WIRED_LTC = (
    "note: the wired ltc has not learned the report's cart-pole, where the same wiring of cfc or ltc_synaptic "
    'neurons solves it (experiments/RESULTS.md, "A wired policy on the cart-pole")'
)


def wiring_defaults(cfg: TrainConfig, outputs: int) -> tuple[TrainConfig, list[str]]:
    """``cfg`` with the wiring's arguments that follow from the policy where left out (its motor
    neurons: the ``outputs`` the policy's head reads, the action's size), and the notes the run's
    first lines give on its wiring: what was chosen, and that the wired ltc does not learn the
    report's task."""
    if not cfg.wiring:
        return cfg, []
    notes = []
    args = with_defaults(cfg.units, outputs, cfg.wiring, **cfg.wiring_args)
    if args != cfg.wiring_args:
        chosen = json.dumps({k: v for k, v in args.items() if k not in cfg.wiring_args})
        notes.append(
            f"--wiring {cfg.wiring}: {chosen}, from the action's size {outputs} and --units {cfg.units} "
            "(--wiring-args sets them)"
        )
        cfg = dataclasses.replace(cfg, wiring_args=args)
    if cfg.policy == "ltc":
        notes.append(WIRED_LTC)
    return cfg, notes


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    """(fn's result, its wall time in seconds)."""
    start = time.perf_counter()
    return fn(), time.perf_counter() - start


@dataclasses.dataclass
class Parts:
    """The parts of a run that hold compiled programs: the policy, the algorithm (its optimizer and
    update), the action sampler's random stream and the runner (its act step and rollout loop)."""

    policy: ActorCritic
    alg: Algorithm
    generator: tf.random.Generator
    runner: Runner


class Trainer:
    """Builds everything a run needs and, with ``resume``, restores the folder's checkpoint; writes
    nothing until ``train``, so bad input or a corrupt folder fails here with the folder unchanged.
    A folder without a checkpoint (stopped before its first one) has nothing to resume: it starts over."""

    overlaps = False  # whether this loop runs the update beside the next rollout (``--overlap``)

    def __init__(self, cfg: TrainConfig, run_dir: str, resume: bool = False):
        if cfg.overlap != self.overlaps:  # a config must not be trained by a loop that ignores its --overlap
            raise ValueError(
                f"--overlap {str(cfg.overlap).lower()} is not what {type(self).__name__} runs: build the loop "
                "with derl_rnn.trainers.trainer_class(cfg)"
            )
        self.cfg, self.run_dir = cfg, run_dir
        use_cores(cfg.cores)  # first: the threads TensorFlow starts with its first op inherit the cores
        use_threads(cfg.threads)  # and it fixes their number then
        keras.utils.set_random_seed(cfg.seed)
        self.envs = make_training_envs(EnvSpec.of(cfg), cfg.num_envs)
        cfg, self.notes = wiring_defaults(cfg, action_size(self.envs.single_action_space))
        self.cfg = cfg
        spaces = self.envs.single_observation_space, self.envs.single_action_space
        fresh = build_policy(cfg, *spaces)  # the seed's initial weights, whether or not its programs are kept
        check_memory(fresh, min(cfg.steps_per_env, -(-cfg.total_steps // cfg.num_envs)), cfg.num_envs)
        self.obs_norm = ObsNormalizer(fresh.parts, enabled=cfg.norm_obs)
        self.reward_scaler = RewardScaler(cfg.num_envs, cfg.gamma, enabled=cfg.norm_reward)
        self.rng = np.random.default_rng(cfg.seed)
        parts = self.build_parts(fresh, spaces)
        self.policy, self.alg, self.generator, self.runner = parts.policy, parts.alg, parts.generator, parts.runner
        self.env_steps = self.update = 0
        self.saved_env_steps: int | None = None  # the env steps of the folder's checkpoint; None: it has none
        self.stop_signal: int | None = None  # what stopped train() early, if a signal did
        self.recent = collections.deque(maxlen=20)  # last 20 episodes: (return, length)
        run_folder.check_free(run_dir)  # before reading a checkpoint that another run may be writing
        self.resumed = resume and run_folder.is_run(run_dir)
        if self.resumed:
            self.restore()
            self.saved_env_steps = self.env_steps
            self.check_history()

    def build_parts(
        self, policy: ActorCritic, spaces: tuple[gym.Space, gym.Space], actor: ActorCritic | None = None
    ) -> Parts:
        """What the run compiles, built around ``policy``; the runner acts with ``actor`` (default: the
        policy itself) on this Trainer's envs and normalisers."""
        cfg = self.cfg
        generator = tf.random.Generator.from_seed(cfg.seed)
        runner = Runner(
            self.envs,
            actor or policy,
            self.obs_norm,
            self.reward_scaler,
            generator,
            jit=cfg.jit,
            reset_state=cfg.reset_state,
        )
        return Parts(policy, ALGORITHMS[cfg.alg](policy, cfg), generator, runner)

    def save(self) -> None:
        info = {
            "step": self.env_steps,  # the checkpoint's key, as progress.csv's column
            "update": self.update,
            "rng": self.rng.bit_generator.state,
            "recent": list(self.recent),
        }
        arrays = {
            "obs_norm": self.obs_norm.state(),
            "reward_scaler": self.reward_scaler.state(),
            "generator": {"state": self.generator.state.numpy()},
        }
        checkpoint.save(run_folder.checkpoint_path(self.run_dir), self.policy, self.alg.optimizer, info, arrays)
        every = self.cfg.keep_checkpoints
        if every and self.env_steps // every > (self.saved_env_steps or 0) // every:
            run_folder.keep_checkpoint(self.run_dir, self.env_steps)

    def restore(self) -> None:
        info, arrays = checkpoint.load(run_folder.checkpoint_path(self.run_dir), self.policy, self.alg.optimizer)
        self.env_steps, self.update = info["step"], info["update"]
        self.rng.bit_generator.state = info["rng"]
        self.recent.extend(tuple(e) for e in info["recent"])
        self.obs_norm.load(arrays.get("obs_norm", {}))  # none saved: no Box part
        self.reward_scaler.load(arrays["reward_scaler"])
        self.generator.reset(arrays["generator"]["state"])

    def check_history(self) -> None:
        """A resume rewrites TensorBoard's events from ``progress.csv`` (``Logger``): refuse where
        that would lose points, a curve that ends before the checkpoint beside events that do not."""
        path, tb = os.path.join(self.run_dir, PROGRESS), os.path.join(self.run_dir, TENSORBOARD)
        rows = read_rows(path) if os.path.isfile(path) else []
        last = int(rows[-1]["step"]) if rows else 0
        if last < self.env_steps and os.path.isdir(tb) and os.listdir(tb):
            what = "is missing" if not os.path.isfile(path) else f"ends at step {last:,}"
            raise ValueError(
                f"{path} {what}, before the checkpoint's step {self.env_steps:,}; resuming would rebuild {tb} from it "
                f"and lose the curve: restore {PROGRESS}, or move {tb} away to resume without the history"
            )

    def iterate(self) -> tuple[dict, list]:
        """One update: collect, cut into windows, update -> (metrics, episodes that ended in the
        rollout it trained on)."""
        rollout, rollout_s = timed(lambda: self._collect(self.env_steps))
        metrics, update_s = timed(lambda: self._learn(rollout))
        metrics.update(rollout_s=rollout_s, update_s=update_s, iteration_s=rollout_s + update_s)
        return self._advance(rollout, metrics)

    def _collect(self, collected: int) -> Rollout:
        """The next rollout, once ``collected`` env steps have been: no more than the run's total."""
        cfg = self.cfg
        if self.alg.collects_episodes and self.update > 0:
            self.runner.reset()
        left = -(-(cfg.total_steps - collected) // cfg.num_envs)  # end at the requested count
        episodes = self.alg.collects_episodes  # then envs play unequal lengths: the budget keeps the total
        budget = cfg.total_steps - collected if episodes else None
        return self.runner.collect(min(cfg.steps_per_env, left), episodes, budget, first_step=collected)

    def _learn(self, rollout: Rollout) -> dict:
        return self.alg.update(self.alg.prepare(rollout), self.env_steps / self.cfg.total_steps, self.rng)

    def _advance(self, rollout: Rollout, metrics: dict) -> tuple[dict, list]:
        self.env_steps += rollout.steps
        self.update += 1
        self.recent.extend(rollout.episodes)
        return metrics, rollout.episodes

    def train(self) -> None:
        """Train to ``cfg.total_steps``. Ctrl-C (or SIGTERM, SIGHUP) stops after the current update
        with a checkpoint; a second stops at once, at the last checkpoint. Either raises
        KeyboardInterrupt, with the signal in ``stop_signal``; ``saved_env_steps`` says where the run can
        go on from."""
        lock = run_folder.Lock(self.run_dir)  # makes the folder; Busy, before any write, if another run has it
        try:
            self._prepare_folder()
            self._loop()
        finally:
            self.envs.close()
            lock.release()

    def _prepare_folder(self) -> None:
        history = os.path.join(self.run_dir, run_folder.HISTORY)
        remove_temporaries(self.run_dir, history)
        if not self.resumed:  # what a run stopped before its first checkpoint left
            discard_logs(self.run_dir)
            shutil.rmtree(history, ignore_errors=True)
        if not self.resumed or run_folder.read_config(self.run_dir) != self.cfg:
            run_folder.write_config(self.cfg, self.run_dir)
        # at every start: a resumed folder that lacks the spaces gains them
        run_folder.write_spaces(self.run_dir, self.envs.single_observation_space, self.envs.single_action_space)
        print(
            f"run folder: {self.run_dir}  (tensorboard --logdir {os.path.dirname(self.run_dir) or '.'})",
            file=sys.stderr,
        )
        for note in self.notes:
            print(note, file=sys.stderr)

    def _loop(self) -> None:
        cfg = self.cfg
        title = f"{cfg.alg} {cfg.policy} {cfg.env}"
        logger = Logger(self.run_dir, cfg.total_steps, title, resume_step=self.env_steps if self.resumed else None)
        # a resumed run starts fresh episodes, seeded by where it stopped
        self.runner.reset(seed=cfg.seed + 1_000_003 * self.update)
        stop = StopOnInterrupt()
        try:
            with stop:
                while self.env_steps < cfg.total_steps and not stop.requested:
                    metrics, ended = self.iterate()
                    ret, length = np.mean(self.recent, axis=0) if self.recent else (np.nan, np.nan)
                    row = {"update": self.update, "episode_return": float(ret), "episode_length": float(length)}
                    logger.log(self.env_steps, {**row, "episodes": len(ended), **metrics})
                    if self.update % cfg.save_every == 0 or self.env_steps >= cfg.total_steps or stop.requested:
                        self.save()
                        self.saved_env_steps = self.env_steps
            if stop.requested:
                raise KeyboardInterrupt
        finally:
            self.stop_signal = stop.signum
            logger.close()
