"""Run a block with the OpenBLAS libraries of numpy and scipy limited to a few threads.

The formation solver factors 2000 x 2000 matrices; OpenBLAS's threads busy-wait between calls,
so on a machine shared with other jobs (2 cores, load 2-4) two BLAS threads were measured to
make one Cholesky factorisation 20x slower in wall time than one thread (1.0 s against 0.05 s)
while doubling the CPU time. :func:`limited` sets the thread count of every OpenBLAS loaded in
the process through its own ``*_set_num_threads`` entry point and restores it afterwards; when
none is found (another BLAS) it does nothing. Results do not depend on it beyond rounding.

Thread count: ``$CNO_ANALYSIS_THREADS`` if set (the simulator's variable), else 1.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os

__all__ = ["limited", "default_threads"]


def default_threads() -> int:
    try:
        return max(1, int(os.environ.get("CNO_ANALYSIS_THREADS", "1")))
    except ValueError:
        return 1


@functools.cache
def _controls() -> tuple:
    """(get, set) pairs of the OpenBLAS libraries mapped into this process."""
    import numpy  # noqa: F401  (load the libraries first)
    import scipy.linalg  # noqa: F401

    paths = set()
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            for line in fh:
                part = line.split()
                if len(part) >= 6 and "openblas" in part[-1].lower():
                    paths.add(part[-1])
    except OSError:
        return ()
    out = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in (("scipy_openblas_get_num_threads64_",
                                    "scipy_openblas_set_num_threads64_"),
                                   ("scipy_openblas_get_num_threads",
                                    "scipy_openblas_set_num_threads"),
                                   ("openblas_get_num_threads", "openblas_set_num_threads")):
            get = getattr(lib, get_name, None)
            put = getattr(lib, set_name, None)
            if get is not None and put is not None:
                get.restype = ctypes.c_int
                get.argtypes = []
                put.restype = None
                put.argtypes = [ctypes.c_int]
                out.append((get, put))
                break
    return tuple(out)


@contextlib.contextmanager
def limited(threads: int | None = None):
    """Context manager: OpenBLAS limited to ``threads`` (default :func:`default_threads`)."""
    threads = default_threads() if threads is None else threads
    saved = []
    for get, put in _controls():
        before = get()
        saved.append((put, before))
        if before != threads:
            put(threads)
    try:
        yield
    finally:
        for put, before in saved:
            put(before)
