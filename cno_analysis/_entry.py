"""The command line's entry (the ``cno-analysis`` script and ``python -m cno_analysis``).

Ctrl-C at any moment after this module starts gives exactly one line and exit code 130, never a
traceback: the interrupt handler of :mod:`cno_analysis.interrupt` is installed before the heavy
imports (the CLI, then numpy, CasADi, ... on first use), and an interrupt that arrives before
:func:`cno_analysis.cli.main` has taken over (while importing it, parsing the arguments, or
after it restored the streams) is caught here. ``import cno_analysis`` itself imports nothing
(its names load on first access), so the only earlier moments are the interpreter's start-up
and its ``site`` import, before any code of the package runs.
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130


def _command(argv: list[str]) -> str:
    """The subcommand named on the command line, for the one line (``cno-analysis check: ...``)."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg
    return ""


def run(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (130 after Ctrl-C, with one line).

    Parameters
    ----------
    argv : list of str, optional
        Default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code of :func:`cno_analysis.cli.main`, or 130.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    main_thread = False
    previous = None
    try:
        # everything inside the try: an interrupt while importing these is handled too
        import signal
        import threading

        from . import interrupt   # os, signal, sys only

        main_thread = threading.current_thread() is threading.main_thread()
        if main_thread:
            previous = signal.getsignal(signal.SIGINT)
            interrupt.install()
        from .cli import main

        return main(args)
    except KeyboardInterrupt:
        from . import interrupt

        name = _command(args)
        interrupt.announce(f"cno-analysis{' ' + name if name else ''}: interrupted; nothing "
                           "more was written")
        interrupt.forget_unhandled_mark()   # else the interpreter exits by SIGINT, not 130
        return EXIT_INTERRUPTED
    finally:
        if main_thread:
            from . import interrupt

            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            interrupt.restore_output()
