"""The suite's TensorFlow gets the thread pools a run gets by default (``--threads``), set before
any test's first TensorFlow op fixes them; and the suite runs on every usable core (up to
``WORKERS``) where pytest-xdist is installed (the test extra), one test file per worker
process, so that a file's module fixtures are built once. ``-n 0`` runs it in one process."""

import importlib.util

import pytest

from derl_rnn.config import TrainConfig
from derl_rnn.cpu import usable_cores, use_threads
from derl_rnn.quiet import import_tensorflow

import_tensorflow()  # each worker's, without its C++ start-up lines
use_threads(TrainConfig.__dataclass_fields__["threads"].default)
WORKERS = 4


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: trains for seconds; the quick loop leaves it out (-m 'not slow')")


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """Before xdist reads its options: as many workers as cores, unless ``-n`` was given."""
    option = config.option
    worker = hasattr(config, "workerinput")  # a worker's own workers would go on without end
    if not worker and importlib.util.find_spec("xdist") and getattr(option, "numprocesses", 0) is None:
        cores = min(len(usable_cores()), WORKERS)
        if cores > 1 and not option.collectonly and not getattr(option, "usepdb", False):
            option.numprocesses, option.dist = cores, "loadfile"
