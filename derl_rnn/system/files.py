"""Replacing a run folder's files atomically, so that a kill, a full disk or Ctrl-C at any moment
leaves either the old file or the new one, never a mix, an empty file or a stray partial one.

Every file a run rewrites (``checkpoint.npz``, ``config.json``, a trimmed ``progress.csv``) goes
through ``replace_atomically``: written to ``NAME.tmp``, flushed to disk, then renamed over
``NAME`` (a rename within one folder is atomic on POSIX and Windows).

The fault-injection tests kill a run at a fixed point of its writes with the environment
variable ``DERL_RNN_KILL_BEFORE_REPLACING=NAME[:K]``: the process SIGKILLs itself when the K-th
(default first) new ``NAME`` is written but not yet renamed into place.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
from collections.abc import Iterator
from typing import IO

TEMP_SUFFIX = ".tmp"
KILL_POINT = "DERL_RNN_KILL_BEFORE_REPLACING"
_replacements: collections.Counter = collections.Counter()


def _maybe_kill_here(path: str) -> None:
    point = os.environ.get(KILL_POINT)
    if not point:
        return
    name, _, nth = point.partition(":")
    name_of_path = os.path.basename(path)
    _replacements[name_of_path] += 1
    if name == name_of_path and _replacements[name_of_path] == int(nth or 1):
        os.kill(os.getpid(), signal.SIGKILL)


@contextlib.contextmanager
def naming(path: str) -> Iterator[None]:
    """An OSError inside names ``path`` (a write to a full disk says only "No space left on device")."""
    try:
        yield
    except OSError as e:
        if e.filename:
            raise
        raise OSError(e.errno, e.strerror or str(e), path) from None


@contextlib.contextmanager
def replace_atomically(path: str, mode: str = "w") -> Iterator[IO]:
    """``with replace_atomically(path) as f: f.write(...)``: ``path`` changes only when the block
    succeeds; on any error (a full disk, Ctrl-C) the partial temporary file is removed."""
    tmp = path + TEMP_SUFFIX
    try:
        with naming(path), open(tmp, mode, **({} if "b" in mode else {"newline": ""})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _maybe_kill_here(path)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def remove_temporaries(*folders: str) -> None:
    """Remove what a SIGKILL left half-written in ``folders`` (a kill cannot clean up after itself);
    a folder that does not exist has nothing to remove."""
    for folder in filter(os.path.isdir, folders):
        for name in os.listdir(folder):
            if name.endswith(TEMP_SUFFIX):
                with contextlib.suppress(OSError):
                    os.remove(os.path.join(folder, name))
