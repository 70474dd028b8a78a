"""The simulator's progress line on stderr: bar, steps, elapsed time, rate and ETA.

Plain text (no dependency): one line redrawn with a carriage return at most every
:data:`REDRAW_S` seconds. Shown only when asked (``enabled=True``) or, by default, when stderr is
a terminal, so logs and pipes stay clean. Used as a context manager, the line is finished with a
newline on the way out, whether the run completed, failed or was interrupted, so an error
message or "interrupted" starts on a line of its own.
"""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar", "format_duration"]

#: Seconds between redraws (a terminal redraw costs ~0.1 ms; a step may cost microseconds).
REDRAW_S = 0.25
WIDTH = 30


def format_duration(seconds: float) -> str:
    """``m:ss`` below an hour, ``h:mm:ss`` above; ``?`` when unknown."""
    if not (seconds >= 0 and seconds < 1e8):
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class ProgressBar:
    """``simulate [#####.....]  42.0% 420/1000 steps  0:12 elapsed  35.0 steps/s  ETA 0:17``.

    Parameters
    ----------
    steps : int
        Steps of the run.
    robots : int
        Robots (the rate is also shown in robot-steps per second).
    enabled : bool or None
        None: only when stderr is a terminal.
    stream : file, optional
        Default ``sys.stderr``.
    """

    def __init__(self, steps: int, robots: int = 1, enabled: bool | None = None, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = bool(enabled) and steps > 0
        self.steps = int(steps)
        self.robots = int(robots)
        self.t0 = time.monotonic()
        self.last = -1.0
        self.open = False  # a line is on screen without its newline

    def __enter__(self):
        self.t0 = time.monotonic()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def line(self, k: int, now: float) -> str:
        elapsed = now - self.t0
        frac = k / self.steps
        bar = "#" * int(WIDTH * frac)
        rate = k / elapsed if elapsed > 0 and k > 0 else 0.0
        eta = (self.steps - k) / rate if rate > 0 else float("nan")
        rate_txt = f"{rate:.3g} steps/s ({rate * self.robots:.3g} robot-steps/s)" if rate \
            else "starting"
        eta_txt = "done" if k >= self.steps else f"ETA {format_duration(eta)}"
        return (f"simulate [{bar:<{WIDTH}}] {100 * frac:5.1f}% ({k}/{self.steps} steps)  "
                f"{format_duration(elapsed)} elapsed  {rate_txt}  {eta_txt}")

    def update(self, k: int) -> None:
        """Show step ``k`` (redrawn at most every REDRAW_S seconds, and always at 0 and the
        end)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if 0 < k < self.steps and now - self.last < REDRAW_S:
            return
        self.last = now
        text = self.line(k, now)
        try:
            self.stream.write("\r" + text + "\x1b[K" if self._is_tty() else "\r" + text)
            self.open = True
            if k >= self.steps:
                self.stream.write("\n")
                self.open = False
            self.stream.flush()
        except (OSError, ValueError):  # a closed or full stderr must not stop the run
            self.enabled = False

    def _is_tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def close(self) -> None:
        """End an unfinished line with a newline (idempotent)."""
        if self.open:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self.open = False
