"""Steps a vector env with the policy, recording each step's inner state as an extra observation.

The whole rollout is one compiled TensorFlow call: a ``tf.while_loop`` whose body is the
policy's act step and then the envs' step, the latter a ``tf.numpy_function`` back into Python
(``_env_step``: the envs, episode statistics, observation and reward scaling, all in numpy).
Called from Python once per vector step, the act step costs several times its compiled work in
call overhead; inside the loop it does not. The env step also writes the step into the numpy
arrays of the rollout's ``Collection``, so that the graph's loop holds no more than the act step
and the state it carries; ``collect`` makes that collection the ``Rollout`` it returns.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import sys
import threading

import numpy as np
import tensorflow as tf

from derl_rnn.data.batches import Rollout
from derl_rnn.data.spaces import Obs, allocate, by_key, map_obs, put, to_env
from derl_rnn.envs.backends.base import EnvError
from derl_rnn.envs.normalizers import ObsNormalizer, RewardScaler
from derl_rnn.envs.pipeline import EnvPipeline
from derl_rnn.policy import ActorCritic

COPIES = 3  # the rollout, the sequences gathered from it, and the update's padded copy of those


def check_memory(policy: ActorCritic, steps: int, num_envs: int) -> None:
    """A ValueError (one line, with the figures) when a rollout of ``steps`` x ``num_envs`` and the
    batch made from it cannot fit in the machine's free memory; a warning above half of it."""
    obs = sum(int(np.prod(p.shape)) * np.dtype(p.dtype).itemsize for p in by_key(policy.parts).values())
    per_step = obs + 4 * (policy.state_size + 8)  # the state, and the action, log-prob, value, reward, flags
    need = COPIES * steps * num_envs * per_step
    free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    what = f"--num-envs {num_envs} x --steps-per-env {steps} needs about {need / 1e9:.1f} GB for its rollout and batch"
    if need > free:
        raise ValueError(f"{what}; this machine has {free / 1e9:.1f} GB free: use fewer envs or shorter rollouts")
    if need > free / 2:
        print(f"note: {what}, of {free / 1e9:.1f} GB free", file=sys.stderr)


_threads_kept: set[int] = set()


def keep_thread_state() -> None:
    """TensorFlow runs a ``numpy_function`` on a thread of its own, which it gives a Python thread
    state on entry and takes it back from on return (``PyGILState_Ensure`` and ``_Release``); one
    more ``Ensure``, never released, keeps the state for the thread's life, so that later calls
    skip making and freeing it. Call it from inside the function."""
    if threading.get_ident() not in _threads_kept:
        _threads_kept.add(threading.get_ident())
        ctypes.pythonapi.PyGILState_Ensure()


@dataclasses.dataclass
class Collection:
    """One rollout as the loop's env step fills it in: vector step ``t`` goes into ``arrays`` at
    ``t`` and onto the lists."""

    arrays: dict[str, Obs]  # (T, N, ...) for each of ``Rollout.step_fields()``, made before the loop
    first_step: int  # so that an env's fault names the run's step, not the rollout's
    # (t, the final observations normalised, the state after them, which envs were truncated): the
    # value a truncated episode ends on, computed in one call per step once the loop is done
    truncations: list[tuple[int, Obs, np.ndarray, np.ndarray]] = dataclasses.field(default_factory=list)
    episodes: list[tuple[float, int]] = dataclasses.field(default_factory=list)  # (the env's return, length)
    # what the env step raised; TensorFlow turns it into an error of its own, so collect raises this one
    error: BaseException | None = None


class Runner:
    """Collects (T, N) rollouts. The state going into an episode's first step is zeros, or with
    ``reset_state`` false the state the episode before ended with (zeros at the run's start)."""

    def __init__(
        self,
        envs: EnvPipeline,
        policy: ActorCritic,
        obs_norm: ObsNormalizer,
        reward_scaler: RewardScaler,
        generator: tf.random.Generator,
        *,
        jit: bool = True,
        reset_state: bool = True,
    ):
        self.policy, self.n, self.reset_state = policy, envs.num_envs, reset_state
        self.attach(envs, obs_norm, reward_scaler)
        self.act = policy.make_act(generator, jit=jit)
        self.value = policy.make_value()
        parts = policy.parts
        # a dict observation's keys in tf.nest's order, in which its leaves pass through numpy_function
        self.obs_keys = sorted(parts) if isinstance(parts, dict) else None
        # the rollout ``collect`` is collecting: the compiled loop's callback, traced once, finds it here
        self._collection: Collection | None = None
        self.loop = self._compile_loop()

    def attach(self, envs: EnvPipeline, obs_norm: ObsNormalizer, reward_scaler: RewardScaler) -> None:
        """Collect from ``envs`` (as many as the compiled loop's) with these normalisers: a later run
        of a warm session (``derl_rnn.trainers.warm``) brings its own to the same compiled loop."""
        if envs.num_envs != self.n:
            raise ValueError(f"the runner's loop is compiled for {self.n} envs, not {envs.num_envs}")
        self.envs, self.obs_norm, self.reward_scaler = envs, obs_norm, reward_scaler
        self.to_env = to_env(envs.single_action_space)

    def reset(self, seed: int | None = None) -> None:
        obs = self.envs.reset(seed=seed)
        self.obs = self.obs_norm(obs, update=True)
        self.state = self.policy.initial_state(self.n)

    def _env_step(self, t, *args) -> list[np.ndarray]:
        """The envs' half of vector step ``t``, called from inside the compiled loop with the act
        step's inputs and outputs (obs as its flattened leaves, state, action, logp, value, live,
        next state), which it stores in the collection. -> the next observations' leaves,
        normalised, and done."""
        keep_thread_state()
        c = self._collection
        try:
            k = len(self.obs_keys) if self.obs_keys else 1
            obs = dict(zip(self.obs_keys, args[:k])) if self.obs_keys else args[0]
            state, action, logp, value, live, next_state = args[k:]
            s = self.envs.step(self.to_env(action))
            done = s.terminated | s.truncated
            ended = done & live
            c.episodes += [(float(r), int(n)) for r, n in zip(s.episode_return[ended], s.episode_length[ended])]
            if self.policy.has_critic and s.truncated.any():  # bootstrapped from after the loop
                # normalised before this step's observations move the statistics, as the policy saw its episode
                c.truncations.append((t, self.obs_norm(s.final_obs), next_state.copy(), s.truncated))
            reward = self.reward_scaler(s.reward, done)
            step = dict(obs=obs, state=state, action=action, logp=logp, value=value, reward=reward, valid=live)
            step.update(terminated=s.terminated, truncated=s.truncated)
            for key, x in step.items():
                put(c.arrays[key], t, x)
            return [*self._leaves(self.obs_norm(s.obs, update=True)), done]
        except BaseException as e:
            if isinstance(e, EnvError):
                e.step = c.first_step + (int(t) + 1) * self.n  # the run's steps once this vector step is done
            c.error = e
            raise

    def _leaves(self, obs) -> list[np.ndarray]:
        return [obs[k] for k in self.obs_keys] if self.obs_keys else [obs]

    def _compile_loop(self) -> tf.types.experimental.ConcreteFunction:
        """(obs, state, steps, budget, one_episode_each) -> (vector steps taken, obs, state after
        the last); the steps themselves are written into the collection; see ``collect``."""
        n, h = self.n, self.policy.state_size
        act = self.act
        obs_spec = self.policy.obs_spec(n)
        leaf_specs = tf.nest.flatten(obs_spec)
        spec = [
            obs_spec,
            tf.TensorSpec((n, h), tf.float32),
            tf.TensorSpec((), tf.int32),
            tf.TensorSpec((), tf.int64),
            tf.TensorSpec((), tf.bool),
        ]

        def budgeted(live: tf.Tensor, left: tf.Tensor) -> tf.Tensor:
            return live & (tf.cumsum(tf.cast(live, tf.int64)) <= left)

        @tf.function(input_signature=spec, autograph=False)
        def loop(obs, state, steps, budget, one_episode_each):
            def cond(t, obs, state, live, counted):
                return (t < steps) & tf.reduce_any(budgeted(live, budget - counted))

            def body(t, obs, state, live, counted):
                live = budgeted(live, budget - counted)
                action, logp, v, next_state = act(obs, state)
                *leaves, done = tf.numpy_function(
                    self._env_step,
                    [t, *tf.nest.flatten(obs), state, action, logp, v, live, next_state],
                    [s.dtype for s in leaf_specs] + [tf.bool],
                    True,
                )
                for leaf, s in zip(leaves, leaf_specs):
                    leaf.set_shape(s.shape)
                next_obs = tf.nest.pack_sequence_as(obs_spec, leaves)
                done = tf.ensure_shape(done, (n,))
                counted += tf.reduce_sum(tf.cast(live, tf.int64))
                live = tf.where(one_episode_each, live & ~done, live)
                if self.reset_state:
                    next_state = tf.where(done[:, None], 0.0, next_state)
                return t + 1, next_obs, next_state, live, counted

            start = (tf.constant(0), obs, state, tf.ones(n, tf.bool), tf.constant(0, tf.int64))
            t, obs, state, _, _ = tf.while_loop(cond, body, start)
            return t, obs, state

        return loop.get_concrete_function()

    def _allocate(self, steps: int) -> dict[str, Obs]:
        """Empty (steps, N, ...) arrays for ``_env_step`` to fill."""
        n, action = self.n, self.act.structured_outputs[0]
        shapes = {"state": (self.policy.state_size,), "action": action.shape[1:]}
        dtypes = {"action": action.dtype.as_numpy_dtype} | dict.fromkeys(("terminated", "truncated", "valid"), bool)
        arrays = {
            k: np.zeros((steps, n, *shapes.get(k, ())), dtypes.get(k, np.float32))
            for k in Rollout.step_fields()
            if k != "obs"
        }
        return arrays | {"obs": allocate(self.policy.parts, (steps, n))}

    def collect(
        self, steps: int, one_episode_each: bool = False, budget: int | None = None, first_step: int = 0
    ) -> Rollout:
        """``steps`` vector steps; with ``one_episode_each`` envs whose first episode ended stop
        counting (their later steps are ``valid = False``) and the loop ends once all have. With a
        ``budget``, no more than that many valid steps: the envs past it sit the rest out, so that
        training ends on its total (all envs step together, so a budget cuts some of them short).
        ``first_step``: the run's env steps before this rollout, so that an env's fault names the run's step."""
        collection = self._collection = Collection(self._allocate(steps), first_step)
        limit = np.iinfo(np.int64).max if budget is None else budget
        try:
            taken, obs, state = self.loop(self.obs, self.state, steps, limit, one_episode_each)
        except tf.errors.OpError:
            if collection.error is None:
                raise
            raise collection.error from None
        finally:
            self._collection = None
        self.obs, self.state = tf.nest.map_structure(lambda x: x.numpy(), obs), state.numpy()
        arrays = {k: map_obs(lambda a: a[: int(taken)], a) for k, a in collection.arrays.items()}
        for t, final_obs, next_state, truncated in collection.truncations:  # the value a truncated episode ends on
            arrays["final_value"][t] = np.where(truncated, self.value(final_obs, next_state).numpy(), 0.0)
        last_value = (
            self.value(self.obs, self.state).numpy() if self.policy.has_critic else np.zeros(self.n, np.float32)
        )
        bad = [k for k in ("action", "state", "value") if not np.isfinite(arrays[k]).all()]
        if bad or not np.isfinite(self.state).all():
            raise FloatingPointError(
                f"non-finite {', '.join(bad or ['state'])} while acting (the policy diverged in the rollout, "
                "before any update on it); no checkpoint was written after it"
            )
        return Rollout(**arrays, last_value=last_value, episodes=collection.episodes)
