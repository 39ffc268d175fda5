"""The ``async`` backend: each env in a subprocess of its own, gymnasium's ``AsyncVectorEnv``.

It is for envs whose step is slow enough that stepping them on other cores pays for a round trip
through a pipe on every step; the envs are built in their subprocesses, so they need not pickle.
It gives the same numbers as ``serial``, bit for bit (``tests/test_runner.py``).
"""

from __future__ import annotations

import functools
import os
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import logger as gym_logger
from gymnasium.vector import AutoresetMode

from derl_rnn.data.spaces import Obs
from derl_rnn.envs.backends.base import EnvError, VecStep, env_failure, misfit_step
from derl_rnn.envs.make import make_base_env
from derl_rnn.envs.spec import EnvSpec

T = TypeVar("T")


class _NamedFaults(gym.Wrapper):
    """In an env's subprocess: what the env raises or returns amiss becomes an ``EnvError`` that
    names it, as the serial backend names it; gymnasium's worker sends it to the trainer. The
    traceback follows the message's first line, which is all the trainer prints."""

    def __init__(self, env: gym.Env, where: str):
        super().__init__(env)
        self.where = where

    def _failed(self, call: str, e: Exception, returned: Any = None) -> EnvError:
        error = env_failure(self.where, call, e, returned)
        return EnvError(f"{error}\n{traceback.format_exc()}")

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        try:
            return self.env.reset(**kwargs)
        except Exception as e:
            raise self._failed("reset()", e) from None

    def step(self, action: Any) -> tuple:
        returned = None
        try:
            returned = self.env.step(action)
            if misfit := misfit_step(returned):  # here, not where gymnasium's worker unpacks it
                raise ValueError(misfit)
        except Exception as e:
            raise self._failed("step()", e, returned) from None
        return returned


def _make(spec: EnvSpec, i: int, num_envs: int, trainer: int) -> gym.Env:
    """Env ``i``, built in its subprocess (and once in the ``trainer``'s process, for the spaces).
    A subprocess first leaves the trainer's session: a terminal's Ctrl-C, ``timeout`` and ``kill --
    -PGID`` signal the trainer's whole process group, and the trainer, which stops after its update
    with a checkpoint, needs its envs until then. It closes them, or they see it gone."""
    if os.getpid() != trainer:
        os.setsid()
    return _NamedFaults(make_base_env(spec), f"env {i} of {num_envs} ({spec.id})")


class SubprocessEnvs:
    """``num_envs`` copies of ``make_base_env(spec)``, each stepped in a subprocess."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        makes = [functools.partial(_make, spec, i, num_envs, os.getpid()) for i in range(num_envs)]
        self.envs = gym.vector.AsyncVectorEnv(makes, autoreset_mode=AutoresetMode.SAME_STEP)
        self.id, self.num_envs = spec.id, num_envs
        self.single_observation_space = self.envs.single_observation_space
        self.single_action_space = self.envs.single_action_space
        self.failed = False  # an env failed: close ends the subprocesses without a word to them

    def _call(self, call: str, fn: Callable[[], T]) -> T:
        """``fn()``, the envs' failures as one ``EnvError`` naming the env (the subprocess's traceback
        in a note), without gymnasium's log of them on stderr."""
        quiet, gym_logger.min_level = gym_logger.min_level, gym_logger.ERROR + 1
        try:
            return fn()
        except EnvError as e:
            self.failed = True
            message, _, trace = str(e).partition("\n")
            error = EnvError(message)
            error.add_note(f"in the env's subprocess:\n{trace}")
            raise error from None
        except (EOFError, BrokenPipeError, ConnectionResetError) as e:
            self.failed = True
            raise EnvError(self._gone(call)) from e
        except Exception as e:  # gymnasium's, about what an env returned
            self.failed = True
            raise env_failure(f"an env of {self.num_envs} ({self.id})", call, e) from e
        finally:
            gym_logger.min_level = quiet

    def _gone(self, call: str) -> str:
        for process in self.envs.processes:
            process.join(timeout=1.0)  # an ended subprocess has its exit status within moments
        ended = [(str(i), str(p.exitcode)) for i, p in enumerate(self.envs.processes) if p.exitcode is not None]
        envs, codes = (", ".join(column) for column in zip(*ended)) if ended else ("?", "?")
        many = "es" if len(ended) > 1 else ""
        return (
            f"the subprocess{many} of env{'s' * bool(many)} {envs} of {self.num_envs} ({self.id}) ended "
            f"(exit status{many} {codes}) in {call} without an exception: killed, out of memory, or crashed "
            "in native code"
        )

    def reset(self, seed: int | None = None) -> Obs:
        return self._call("reset()", lambda: self.envs.reset(seed=seed)[0])

    def step(self, actions: np.ndarray) -> VecStep:
        return self._call("step()", lambda: VecStep.from_gymnasium(*self.envs.step(actions)))

    def close(self) -> None:
        if not self.failed:
            self.envs.close()
            return
        # gymnasium's close would wait on a pipe whose subprocess is gone: end them without a word
        for process in self.envs.processes:
            if process.is_alive():
                process.terminate()
            process.join()
        self.envs.closed = True
