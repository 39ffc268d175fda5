"""Env worker processes: ``--env-workers K`` splits the runner's envs into K contiguous groups,
each stepped by a process of its own (``SerialEnvs``), on other cores than TensorFlow's.

The runner still makes one act call for all envs, then sends each group its actions, and the
groups step at the same time. Nothing the policy sees changes: the same envs with the same
seeds and the same actions, so the rollout is bit-for-bit the in-process one. (Not one act
call per group, to act on one group while another steps: each call costs more than stepping
its envs, and XLA's floats change with the batch size.)
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from derl_rnn.cpu import usable_cores
from derl_rnn.envs.make import make_env
from derl_rnn.envs.serial import SerialEnvs, VecStep
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.spaces import Obs, concat

# A process that blocks on its socket for longer than a few tenths of a millisecond is slow to
# wake on this kind of virtual machine, slower than the env step it waits for; so each side
# polls for up to this long first, where every process has a core of its own.
SPIN_S = 0.002


def _spin(conn: Connection, seconds: float) -> None:
    """Polls for a message for up to ``seconds`` before the caller blocks on it."""
    deadline = time.perf_counter() + seconds
    while not conn.poll() and time.perf_counter() < deadline:
        pass


def serve(fd: int) -> None:
    """A worker's main: builds the group the parent describes on socket ``fd``, then steps it on
    request until told to close or the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the trainer's: it needs its envs until it stops
    conn = Connection(fd)
    num_envs, spin, spec = conn.recv()
    envs = SerialEnvs(num_envs, spec)
    try:
        while True:
            _spin(conn, spin)
            command, arg = conn.recv()
            if command == "close":
                break
            try:
                if command == "step":
                    envs.send(0, arg)
                    out = envs.receive(0)
                else:
                    out = envs.reset(seed=arg)
                conn.send((True, out))
            except Exception as e:  # the parent raises it, naming the worker
                conn.send((False, f"{type(e).__name__}: {e}"))
    except (EOFError, OSError):  # the trainer is gone: nothing to say
        pass
    finally:
        envs.close()


class WorkerEnvs:
    """The envs in ``spec.workers`` contiguous groups, each stepped by a worker process.

    A worker is a fresh interpreter that imports only gymnasium and this module (not
    TensorFlow, not the caller's script, as multiprocessing's spawn would), in a session of
    its own so that the terminal's Ctrl-C reaches only the trainer. It exits when its socket
    closes, so a killed trainer leaves none behind."""

    def __init__(self, num_envs: int, spec: EnvSpec):
        workers = spec.workers
        probe = make_env(spec)  # a bad id or option fails here, as a ValueError, before any worker
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        probe.close()
        self.num_envs = num_envs
        self.groups = [(int(g[0]), int(g[-1]) + 1) for g in np.array_split(np.arange(num_envs), workers)]
        # the worker imports derl_rnn from where this process did, installed or not
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        cores = len(usable_cores())
        self.spin = SPIN_S if workers < cores else 0.0  # else spinning takes turns
        if workers >= cores:
            fewer = "0" if cores == 1 else f"0 to {cores - 1}"
            print(
                f"note: --env-workers {workers} on {cores} usable core(s): the trainer and its workers take turns "
                f"on them, which is slower than --env-workers {fewer}",
                file=sys.stderr,
            )
        self.conns, self.workers = [], []
        for lo, hi in self.groups:
            mine, theirs = socket.socketpair()
            code = f"from derl_rnn.envs.workers import serve; serve({theirs.fileno()})"
            worker = subprocess.Popen(
                [sys.executable, "-c", code], pass_fds=[theirs.fileno()], env=env, start_new_session=True
            )
            theirs.close()
            conn = Connection(mine.detach())
            conn.send((hi - lo, self.spin, spec))
            self.conns.append(conn)
            self.workers.append(worker)

    def reset(self, seed: int | None = None) -> Obs:
        """Env i gets seed + i, as in one gymnasium vector env."""
        for conn, (lo, _) in zip(self.conns, self.groups):
            conn.send(("reset", None if seed is None else seed + lo))
        return concat([self._answer(g) for g in range(len(self.groups))])

    def send(self, group: int, actions: np.ndarray) -> None:
        try:
            self.conns[group].send(("step", actions))
        except OSError:
            raise self._died(group) from None

    def receive(self, group: int) -> VecStep:
        return self._answer(group)

    def _answer(self, group: int) -> Any:
        """The group's reply. Raises ChildProcessError (an OSError: the run stops at its last
        checkpoint, as on a full disk) when the worker died or its envs raised."""
        try:
            _spin(self.conns[group], self.spin)
            ok, out = self.conns[group].recv()
        except (EOFError, OSError):
            raise self._died(group) from None
        if not ok:
            raise ChildProcessError(f"env worker {group} of {len(self.groups)}: {out}")
        return out

    def _died(self, group: int) -> ChildProcessError:
        try:
            status = self.workers[group].wait(timeout=1)
        except subprocess.TimeoutExpired:
            status = "still running"
        return ChildProcessError(f"env worker {group} of {len(self.groups)} died (exit status {status})")

    def close(self) -> None:
        for conn in self.conns:
            try:
                conn.send(("close", None))
            except OSError:
                pass
            conn.close()
        for worker in self.workers:
            try:
                worker.wait(timeout=5)
            except subprocess.TimeoutExpired:
                worker.kill()
                worker.wait()
