"""Where a run computes: TensorFlow's thread pools and the cores the process may run on.

TensorFlow's default is a pool as wide as the machine for the work inside an op (intra-op) and
another for ops that can run side by side (inter-op). The networks here are small: an op takes
microseconds, less than handing it to another core and waking that core, so one thread of each
trains as fast or faster, and leaves the other cores to env subprocesses and parallel runs. For the
same reason a run confined to one core (``--cores``) hands work between its threads without
waking another core; on a virtual machine, where a sleeping core wakes slowly, that is faster
still. Results depend on neither: the same seed gives the same weights.
"""

from __future__ import annotations

import contextlib
import os
import sys

CAN_PIN = hasattr(os, "sched_setaffinity")  # Linux only


def parse_cores(cores: str) -> set[int]:
    """'0' or '2,3' -> the core numbers; '' -> none (no pinning)."""
    try:
        parsed = {int(c) for c in cores.split(",") if c.strip()}
        valid = min(parsed, default=0) >= 0
    except ValueError:
        valid = False
    if not valid:
        raise ValueError(f"--cores {cores!r} is not a comma-separated list of core numbers (0, 1, ...)")
    return parsed


def usable_cores() -> list[int]:
    """The cores this process may run on (off Linux, where that is not known: all of them)."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def use_cores(cores: str) -> None:
    """Confine every thread of this process, and every thread and process it starts later, to
    ``cores`` ('' leaves them where the OS puts them)."""
    wanted = parse_cores(cores)
    if not wanted:
        return
    if not CAN_PIN:
        raise ValueError(f"--cores {cores} needs Linux (this OS has no os.sched_setaffinity); leave it out")
    usable = usable_cores()
    if not wanted <= set(usable):
        raise ValueError(f"--cores {cores}: this process may run on cores {','.join(map(str, sorted(usable)))} only")
    for thread in os.listdir("/proc/self/task"):  # a thread's affinity is its own; new ones inherit it
        with contextlib.suppress(ProcessLookupError):  # it ended meanwhile
            os.sched_setaffinity(int(thread), wanted)


def use_threads(threads: int) -> None:
    """``threads`` intra- and inter-op threads for this process (0: TensorFlow's default, one per
    core). Where TensorFlow already started with other pools, they stay, and a note says so."""
    import tensorflow as tf  # here: the config checks --cores with this module, before TensorFlow's quiet import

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
