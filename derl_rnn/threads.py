"""TensorFlow's thread pools: how many threads run its ops, fixed by its first op.

TensorFlow's default is a pool as wide as the machine for the work inside an op (intra-op) and
another for ops that can run side by side (inter-op). The networks here are small: an op takes
microseconds, less than handing it to another core and waking that core, so one thread of each
trains as fast or faster, and leaves the other cores to env workers and parallel runs. Results do
not depend on it: the same seed gives the same weights with one thread or many.
"""

from __future__ import annotations

import sys

import tensorflow as tf


def use_threads(threads: int) -> None:
    """``threads`` intra- and inter-op threads for this process (0: TensorFlow's default, one per
    core). Where TensorFlow already started with other pools, they stay, and a note says so."""
    pools = tf.config.threading
    now = (pools.get_inter_op_parallelism_threads(), pools.get_intra_op_parallelism_threads())
    if now == (threads, threads):
        return
    try:
        pools.set_inter_op_parallelism_threads(threads)
        pools.set_intra_op_parallelism_threads(threads)
    except RuntimeError:  # TensorFlow makes its pools with its first op
        print(
            f"note: --threads {threads} not applied: TensorFlow already runs in this process with "
            f"{now[0]} inter-op and {now[1]} intra-op threads (0: one per core); set it before TensorFlow's first op",
            file=sys.stderr,
        )
