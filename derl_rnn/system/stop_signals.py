"""How a run stops on a signal: after its update with a checkpoint, or at once when asked twice.

A run that a launcher started also stops when the launcher dies, even by SIGKILL, instead of
training on as an orphan: it asks Linux for ``LAUNCHER_GONE`` at its parent's death. Linux sends
that signal once for every thread of the parent that exits while it is the run's parent (a
launcher with a pool of threads sends it several times within a millisecond), so its repeats
are one request, never the second signal that stops at once. No TensorFlow is imported here.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading

PR_SET_PDEATHSIG = 1  # prctl's option (linux/prctl.h)
DIE_WITH_PARENT = "DERL_RNN_DIE_WITH_PARENT"  # the launcher's pid, set by it for the runs it starts
LAUNCHER_GONE = signal.SIGUSR1  # not SIGTERM: its repeats must not read as a second stop


def die_with_parent() -> None:
    """Where a launcher asks for it (Linux): ``LAUNCHER_GONE`` when the launcher dies. Before the
    training loop listens, its default action ends the process, as SIGTERM's would."""
    launcher = os.environ.pop(DIE_WITH_PARENT, "")
    if launcher and sys.platform == "linux":
        ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, LAUNCHER_GONE)
        # a launcher that died during the run's start-up, before the request, left it to init:
        # its pid, not the parent's now, tells
        if str(os.getppid()) != launcher:
            os.kill(os.getpid(), LAUNCHER_GONE)


class StopOnInterrupt:
    """While active, the first SIGINT, SIGTERM (what schedulers send before a kill), SIGHUP (a
    closed terminal) or ``LAUNCHER_GONE`` only sets ``requested`` and ``signum`` (the loop then
    stops at its next clean point); a second SIGINT, SIGTERM or SIGHUP raises KeyboardInterrupt
    where the program is. A SIGHUP ignored when it starts (``nohup``) stays ignored: the run was
    asked to outlive its terminal. Outside the main thread, where Python cannot install handlers,
    the signals keep their defaults."""

    SIGNALS = {
        signal.SIGINT: "Ctrl-C",
        signal.SIGTERM: "SIGTERM",
        signal.SIGHUP: "SIGHUP",
        LAUNCHER_GONE: "the launcher is gone",
    }

    def __init__(self) -> None:
        self.requested, self.signum, self.previous = False, None, {}

    def __enter__(self) -> StopOnInterrupt:
        if threading.current_thread() is threading.main_thread():
            nohup = signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            listened = [s for s in self.SIGNALS if not (nohup and s == signal.SIGHUP)]
            self.previous = {s: signal.signal(s, self._handle) for s in listened}
        return self

    def _handle(self, signum, frame) -> None:
        if self.requested:
            if signum == LAUNCHER_GONE:
                return
            raise KeyboardInterrupt
        self.requested, self.signum = True, signum
        name = self.SIGNALS[signum]
        again = "" if signum == LAUNCHER_GONE else f" ({name} again: stop now)"
        print(f"\n{name}: stopping after this update with a checkpoint{again}", file=sys.stderr)

    def __exit__(self, *exc) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)
