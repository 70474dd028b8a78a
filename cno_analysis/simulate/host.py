"""The host the simulator runs on: the compiled backend's default thread count from the
machine's load, and the cyclic garbage collector held to its young generations during a run.

Neither changes a result (bitwise); both only change how fast a run goes.
"""

from __future__ import annotations

import contextlib
import gc
import os
import time

__all__ = ["PARALLEL_FROM_N", "GC_YOUNG_OBJECTS", "runnable_processes", "default_threads",
           "young_collections_only", "young_collection"]

#: Swarm size from which the compiled backend uses two threads by default.
PARALLEL_FROM_N = 4096


def runnable_processes() -> int | None:
    """Processes (threads) runnable on this machine right now, this one included
    (``procs_running`` of /proc/stat); None where the system does not say."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("procs_running "):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def default_threads(n: int) -> int:
    """The compiled backend's default thread count for ``n`` robots: 1 below
    :data:`PARALLEL_FROM_N`; else 2 (or the core count if smaller), unless every other core is
    busy right now (another runnable process per spare core): then a second thread would only
    wait for its turn (measured on 2 cores with one busy: 2 threads 1.2-1.6x slower than 1).
    The result does not depend on it (bitwise)."""
    cores = os.cpu_count() or 1
    if n < PARALLEL_FROM_N or cores < 2:
        return 1
    # the fewest of three looks a millisecond apart: a short-lived process (a shell command, a
    # kernel worker) does not make a machine busy
    samples = []
    for k in range(3):
        if k:
            time.sleep(1e-3)
        samples.append(runnable_processes())
    if None not in samples and min(samples) - 1 >= cores - 1:
        return 1
    return 2


#: Objects the young generations of Python's cyclic collector may hold during the loop before it
#: runs them (see :func:`young_collections_only`); gc's own first threshold.
GC_YOUNG_OBJECTS = 700


@contextlib.contextmanager
def young_collections_only():
    """A run without the cyclic collector's full passes: automatic collection off, and
    :func:`young_collection` (after every step, and here at the end) runs the two young
    generations instead. A full pass visits every object of the interpreter (45 000 after the
    imports: 16-22 ms, against 0.5 s for a whole fig5 run at N = 1e4) and a run makes no
    reference cycles, so a full pass inside it finds nothing to free: it is deferred to after
    the run, not avoided (``timeit`` disables the collector for the same reason). Cyclic
    garbage a reference callable might make is still collected while young. The collector's
    state is restored."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        young_collection()
        if enabled:
            gc.enable()


def young_collection() -> None:
    """Collect generations 0 and 1 once generation 0 holds :data:`GC_YOUNG_OBJECTS`."""
    if gc.get_count()[0] > GC_YOUNG_OBJECTS:
        gc.collect(1)
