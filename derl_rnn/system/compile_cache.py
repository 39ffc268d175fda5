"""XLA's persistent compilation cache, so that runs of the same shapes compile once.

Every run XLA-compiles its act step and its update; for an LTC that is tens of seconds, paid again
by every seed of a sweep and every resume. TensorFlow can keep the compiled programs on disk
(``--tf_xla_persistent_cache_directory`` in ``TF_XLA_FLAGS``, read when TensorFlow starts), keyed
by the program and the device, and load them in a later process instead of compiling. It changes
no number a run computes. The launcher turns it on for its runs (``ROOT/xla_cache``); a single run
gets it with ``TF_XLA_FLAGS=--tf_xla_persistent_cache_directory=DIR python -m derl_rnn.run ...``.
"""

from __future__ import annotations

import os

FLAG = "--tf_xla_persistent_cache_directory"


def with_cache(env: dict[str, str], folder: str) -> dict[str, str]:
    """``env`` (a process environment) with XLA's cache in ``folder``, unless it names one already."""
    flags = env.get("TF_XLA_FLAGS", "")
    if FLAG in flags:
        return dict(env)
    return {**env, "TF_XLA_FLAGS": f"{flags} {FLAG}={os.path.abspath(folder)}".strip()}
