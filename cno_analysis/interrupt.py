"""Ctrl-C that survives libraries which turn it into an ordinary exception, or report it.

CasADi (and ctypes callbacks) catch the ``KeyboardInterrupt`` raised inside their calls and
re-raise it as ``SystemError`` / ``RuntimeError``; an analysis wrapper that records any exception
as "inconclusive" would then carry on. The CLI installs :func:`install`; every place that
turns an exception into a result calls :func:`reraise_if_interrupted` first.

Libraries also *print* the interrupt on their way out: CasADi's CVODES writes
``rhs failed: KeyboardInterrupt`` and ``At t = ..., the right-hand side routine failed`` to the
C-level stderr, Python writes ``Exception ignored in ...`` for an interrupt inside a callback.
So the handler points file descriptors 1 and 2 at the null device before it raises, and the
CLI's one line goes to the saved descriptor (:func:`announce`); :func:`restore_output` undoes it.
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["install", "requested", "reraise_if_interrupted", "announce", "restore_output",
           "silenced", "forget_unhandled_mark"]

_requested = False
#: fd -> a duplicate of what it pointed to before the interrupt silenced it
_saved: dict[int, int] = {}


def _silence_output() -> None:
    if _saved:
        return
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        return
    try:
        for fd in (1, 2):
            try:
                _saved[fd] = os.dup(fd)
            except OSError:   # closed descriptor: nothing to silence
                continue
            os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def _handler(signum, frame):
    global _requested
    _requested = True
    _silence_output()   # before raising: the messages come as the exception unwinds
    raise KeyboardInterrupt


def install() -> None:
    """Record SIGINT, silence stdout/stderr and raise ``KeyboardInterrupt`` (main thread only)."""
    global _requested
    _requested = False
    signal.signal(signal.SIGINT, _handler)


def requested() -> bool:
    """Whether SIGINT arrived since :func:`install`."""
    return _requested


def silenced() -> bool:
    """Whether the interrupt has pointed stdout and stderr at the null device."""
    return bool(_saved)


def announce(line: str) -> None:
    """Write ``line`` to the real stderr, even while the interrupt keeps it silenced."""
    if 2 in _saved:
        try:
            os.write(_saved[2], (line + "\n").encode("utf-8", "replace"))
        except OSError:
            pass
        return
    print(line, file=sys.stderr, flush=True)


def restore_output() -> None:
    """Point stdout and stderr back where they were before the interrupt."""
    for stream in (sys.stdout, sys.stderr):
        try:    # what was buffered while silenced belongs to the null device
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    while _saved:
        fd, saved = _saved.popitem()
        try:
            os.dup2(saved, fd)
        finally:
            os.close(saved)


def forget_unhandled_mark() -> None:
    """Clear CPython's "unhandled KeyboardInterrupt" mark after the interrupt was handled.

    An interrupt raised inside ``exec`` / ``eval`` of a string (dataclasses and namedtuple build
    their methods that way, so any lazy import may be in one) marks the interpreter even when
    the exception is caught later, and ``python -m cno_analysis`` then kills itself with SIGINT
    at exit (status -2, not 130). An ``exec`` of a string that completes clears the mark
    (CPython's run_eval_code_obj resets it before each evaluation).
    """
    exec("None")  # noqa: S102 - a constant string, for its side effect above


def reraise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` if SIGINT arrived, whatever exception it was turned into."""
    if _requested:
        raise KeyboardInterrupt
