"""TensorFlow imported without its C++ start-up lines: the oneDNN notice, absl's warning about
logging before initialisation, and on a machine without a GPU the failed CUDA probe. They are
noise to a user of the command line; ``TF_CPP_MIN_LOG_LEVEL=0`` (any value) shows them again.

Some of the lines are written by C++ before any log level is read, so the import runs with the
process's stderr (file descriptor 2) pointed at a temporary file, which is replayed if the import
fails.
"""

from __future__ import annotations

import os
import sys
import tempfile

OURS = "DERL_RNN_QUIET_TF"  # set beside our TF_CPP_MIN_LOG_LEVEL: a child process (a launched run) is quiet too


def import_tensorflow() -> None:
    """Import TensorFlow quietly, unless the user set ``TF_CPP_MIN_LOG_LEVEL``."""
    users = "TF_CPP_MIN_LOG_LEVEL" in os.environ and OURS not in os.environ
    if "tensorflow" in sys.modules or users:
        return
    os.environ["TF_CPP_MIN_LOG_LEVEL"] = os.environ[OURS] = "3"  # also hides later C++ warnings, e.g. CUDA's
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            import tensorflow  # noqa: F401
        except BaseException:
            os.dup2(saved, 2)
            caught.seek(0)
            sys.stderr.buffer.write(caught.read())
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
