"""TensorFlow imported without its C++ start-up lines: the oneDNN notice, absl's warning about
logging before initialisation, and on a machine without a GPU the failed CUDA probe. They are
noise to a user of the command line; ``TF_CPP_MIN_LOG_LEVEL=0`` shows them again. A level of 1, 2
or 3 that the user set is kept for what TensorFlow logs later, and the start-up lines stay hidden:
a user who sets a level asks for less, never for more.

Some of the lines are written by C++ before any log level is read, so the import and the probe
of the devices run with the process's stderr (file descriptor 2) pointed at a temporary file,
which is replayed if the import fails.
"""

from __future__ import annotations

import os
import sys
import tempfile


def import_tensorflow() -> None:
    """Import TensorFlow quietly, unless ``TF_CPP_MIN_LOG_LEVEL`` is 0."""
    if "tensorflow" in sys.modules or os.environ.get("TF_CPP_MIN_LOG_LEVEL") == "0":
        return
    # 3 also hides later C++ warnings, e.g. CUDA's; a child process (a launched run) inherits it
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            import tensorflow

            # the devices' probe (a failed CUDA call on a machine without a GPU) logs at the first op
            # otherwise, past a level of 1 or 2; it starts no thread and leaves the thread pools unset
            tensorflow.config.list_physical_devices()
        except BaseException:
            os.dup2(saved, 2)
            caught.seek(0)
            sys.stderr.buffer.write(caught.read())
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
