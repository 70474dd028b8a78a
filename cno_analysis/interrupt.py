"""Ctrl-C that survives libraries which turn it into an ordinary exception.

CasADi (and ctypes callbacks) catch the ``KeyboardInterrupt`` raised inside their calls and
re-raise it as ``SystemError`` / ``RuntimeError``; an analysis wrapper that records any exception
as "inconclusive" would then carry on. The CLI installs :func:`install`; every place that
turns an exception into a result calls :func:`reraise_if_interrupted` first.
"""

from __future__ import annotations

import signal

__all__ = ["install", "requested", "reraise_if_interrupted"]

_requested = False


def _handler(signum, frame):
    global _requested
    _requested = True
    raise KeyboardInterrupt


def install() -> None:
    """Record SIGINT before raising ``KeyboardInterrupt`` (main thread only)."""
    global _requested
    _requested = False
    signal.signal(signal.SIGINT, _handler)


def requested() -> bool:
    """Whether SIGINT arrived since :func:`install`."""
    return _requested


def reraise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` if SIGINT arrived, whatever exception it was turned into."""
    if _requested:
        raise KeyboardInterrupt
