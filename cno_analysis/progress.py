"""Progress of the long-running functions: one kind of argument everywhere.

Every public function that can run for seconds or more takes ``progress: Progress | None``:
a callable receiving one message string, or ``None`` (the default) for silence. That holds
for :func:`cno_analysis.check.run_check`, :func:`cno_analysis.simulate.simulate`,
:func:`cno_analysis.report.build_report`, :func:`cno_analysis.report.regenerate.regenerate`,
:func:`cno_analysis.prove.run_all`, :func:`cno_analysis.repair.repair`,
:func:`cno_analysis.sweep.run_sweep` and :func:`cno_analysis.formation.spacing_curve`.
``lines.append``, ``print`` and a logger's ``info`` all fit.

A running counter (the simulator's steps, the sweep's points, with rate and ETA) sends
:class:`Update` messages, a ``str`` subclass: each one replaces the previous update of the
same counter, and the last one has ``final = True``. A plain callable sees them as ordinary
strings (at most a few per second); :class:`TerminalLines`, what the command line passes,
redraws them in place on one line.

Examples
--------
>>> lines = []
>>> say = checked(lines.append)
>>> say("[1/2] audit ..."); say(Update("simulate 50%")); say(Update("simulate done", final=True))
>>> lines
['[1/2] audit ...', 'simulate 50%', 'simulate done']
>>> import io
>>> out = io.StringIO()
>>> show = TerminalLines(out)
>>> show(Update("sweep: 1/2 points")); show(Update("sweep: 2/2 points", final=True))
>>> show("verdict: pass")
>>> out.getvalue()
'\\rsweep: 1/2 points\\rsweep: 2/2 points\\nverdict: pass\\n'
>>> checked(True)
Traceback (most recent call last):
    ...
TypeError: `progress` must be a callable taking one message string, or None; got True
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable
from typing import IO, Any

__all__ = ["Progress", "Update", "checked", "TerminalLines", "to_stderr"]

#: The type of every ``progress`` argument: called with one message; ``None`` is silence.
Progress = Callable[[str], None]


class Update(str):
    """A message of a running counter: it replaces the previous update of the same counter.

    Parameters
    ----------
    text : str
        The whole line (``simulate [####......]  40.0% ...``).
    final : bool
        The counter's last update: a terminal ends the line after it.

    Examples
    --------
    >>> u = Update("sweep: 2/2 points", final=True)
    >>> u, u.final, isinstance(u, str)
    ('sweep: 2/2 points', True, True)
    """

    final: bool

    def __new__(cls, text: str, final: bool = False) -> Update:
        self = super().__new__(cls, text)
        self.final = bool(final)
        return self


def checked(progress: Any, name: str = "progress") -> Progress | None:
    """``progress`` if it is a callable or ``None``, else a ``TypeError`` naming the argument.

    Parameters
    ----------
    progress : callable or None
        What a caller passed as ``progress``.
    name : str
        The argument's name in the message.

    Returns
    -------
    callable or None
        ``progress`` itself.

    Raises
    ------
    TypeError
        ``progress`` is neither callable nor ``None`` (a ``bool`` included: ``True`` / ``False``
        were the simulator's flag in earlier versions).

    Examples
    --------
    >>> checked(None) is None, checked(print) is print
    (True, True)
    """
    if progress is None:
        return None
    if isinstance(progress, bool) or not callable(progress):
        raise TypeError(f"`{name}` must be a callable taking one message string, or None; "
                        f"got {progress!r}")
    return progress


def from_legacy_flag(progress: Any, function: str) -> Progress | None:
    """Like :func:`checked`, but still takes the ``bool`` flag ``function`` used to take.

    ``False`` is ``None``; ``True`` is :class:`TerminalLines` on stderr. Both warn with a
    ``DeprecationWarning`` (kept for callers written against earlier versions).
    """
    if isinstance(progress, bool):
        warnings.warn(f"{function}(progress={progress}) is deprecated: pass a callable taking "
                      "one message string (cno_analysis.progress.TerminalLines() draws the "
                      "line on stderr), or None for silence", DeprecationWarning, stacklevel=3)
        return TerminalLines() if progress else None
    return checked(progress)


class TerminalLines:
    """Show progress messages on a stream: lines as lines, :class:`Update` redrawn in place.

    Parameters
    ----------
    stream : file, optional
        Default: ``sys.stderr`` at the time of each message.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> with TerminalLines(out) as show:
    ...     show(Update("simulate 10%"))
    >>> out.getvalue()       # closed with a newline: an error message starts on its own line
    '\\rsimulate 10%\\n'
    """

    def __init__(self, stream: IO[str] | None = None) -> None:
        self._stream = stream
        self._open = False    # an update is on screen without its newline

    @property
    def stream(self) -> IO[str]:
        return self._stream if self._stream is not None else sys.stderr

    def __call__(self, message: str) -> None:
        stream = self.stream
        try:
            if isinstance(message, Update):
                isatty = getattr(stream, "isatty", None)
                clear = "\x1b[K" if isatty and isatty() else ""   # erase a longer old line
                stream.write("\r" + message + clear)
                self._open = not message.final
                if message.final:
                    stream.write("\n")
            else:
                if self._open:
                    stream.write("\n")
                    self._open = False
                stream.write(message + "\n")
            stream.flush()
        except (OSError, ValueError):   # a closed or full stderr must not stop the work
            pass

    def close(self) -> None:
        """End an unfinished update line with a newline (idempotent)."""
        if self._open:
            self._open = False
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass

    def __enter__(self) -> TerminalLines:
        return self

    def __exit__(self, *exc: object) -> bool:
        self.close()
        return False


def to_stderr(quiet: bool = False) -> Progress | None:
    """The command line's progress: :class:`TerminalLines` on stderr when stderr is a terminal
    and ``quiet`` is false, else ``None`` (logs and pipes stay clean).

    Parameters
    ----------
    quiet : bool
        ``--quiet`` was given.

    Returns
    -------
    TerminalLines or None

    Raises
    ------
    Nothing of its own.

    Examples
    --------
    >>> to_stderr(quiet=True) is None
    True
    """
    isatty = getattr(sys.stderr, "isatty", None)
    if quiet or not (isatty and isatty()):
        return None
    return TerminalLines()
