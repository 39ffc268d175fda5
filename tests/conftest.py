"""The suite's TensorFlow gets the thread pools a run gets by default (``--threads``), set before
any test's first TensorFlow op fixes them; and the suite runs on every usable core (up to
``WORKERS``) where pytest-xdist is installed (the test extra): tests go to whichever worker
is free, but a file with a module fixture that trains goes to one worker whole, so the fixture
is built once. ``-n 0`` runs the suite in one process. The main process of a run on workers
only hands the tests out, so it does not import TensorFlow: the workers start as soon as it does.

The suite compiles the same small programs in many tests and in the runs they start, so it shares
one XLA compilation cache (``derl_rnn.system.compile_cache``), a folder of its own for the session,
unless ``TF_XLA_FLAGS`` names one; the cache changes no number (``tests/test_compile_cache.py``)."""

import importlib.util
import os
import shutil
import tempfile

import pytest

from derl_rnn.config import TrainConfig
from derl_rnn.system.compile_cache import FLAG, with_cache
from derl_rnn.system.cpu import usable_cores, use_threads
from derl_rnn.system.quiet import import_tensorflow

WORKERS = 4


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: takes seconds (it trains, or starts processes); the quick loop leaves it out (-m 'not slow')"
    )
    if not hasattr(config, "workerinput") and FLAG not in os.environ.get("TF_XLA_FLAGS", ""):
        config.xla_cache = tempfile.mkdtemp(prefix="derl_rnn-tests-xla-")  # the workers inherit the variable
        os.environ["TF_XLA_FLAGS"] = with_cache(dict(os.environ), config.xla_cache)["TF_XLA_FLAGS"]
    if getattr(config, "workerinput", {}).get("loadgroup"):  # a worker parses the command line, not our -n
        config.option.loadgroup = True
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", 0):  # where tests run
        import_tensorflow()  # without its C++ start-up lines
        use_threads(TrainConfig.__dataclass_fields__["threads"].default)


def pytest_unconfigure(config):
    if getattr(config, "xla_cache", None):
        shutil.rmtree(config.xla_cache, ignore_errors=True)


def without_cache_flag() -> str:
    """``TF_XLA_FLAGS`` without the suite's cache: for a test of the cache itself."""
    return " ".join(f for f in os.environ.get("TF_XLA_FLAGS", "").split() if not f.startswith(FLAG))


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """xdist's, on the main process: tell each worker to report the groups, as ``--dist loadgroup`` would."""
    node.workerinput["loadgroup"] = node.config.option.dist == "loadgroup"


# files whose module fixtures train: all of a file's tests on one worker, so the fixture trains once
ONE_WORKER = ("test_faults", "test_export", "test_spaces", "test_readme", "test_analysis", "test_ray")  # longest first


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """Before xdist reads the groups; every other test goes to whichever worker is free. The
    longest work is handed out first (the grouped files, then the slow tests), so that the quick
    tests fill the gaps at the end instead of one worker waiting for the other's last group."""
    for item in items:
        name = item.module.__name__.rsplit(".", 1)[-1]
        if name in ONE_WORKER:
            item.add_marker(pytest.mark.xdist_group(name))
    grouped = {name: i for i, name in enumerate(ONE_WORKER)}
    module = lambda item: item.module.__name__.rsplit(".", 1)[-1]  # noqa: E731
    items.sort(key=lambda item: (grouped.get(module(item), len(grouped)), item.get_closest_marker("slow") is None))


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """Before xdist reads its options: as many workers as cores, unless ``-n`` was given."""
    option = config.option
    worker = hasattr(config, "workerinput")  # a worker's own workers would go on without end
    if not worker and importlib.util.find_spec("xdist") and getattr(option, "numprocesses", 0) is None:
        cores = min(len(usable_cores()), WORKERS)
        if cores > 1 and not option.collectonly and not getattr(option, "usepdb", False):
            option.numprocesses, option.dist = cores, "loadgroup"
