"""The simulator's progress line: bar, steps, elapsed time, rate and ETA.

Plain text (no dependency): the line is sent to the caller's ``progress`` callable as a
:class:`cno_analysis.progress.Update` at most every :data:`REDRAW_S` seconds (and always at
step 0 and at the end); :class:`cno_analysis.progress.TerminalLines` redraws it in place. Used
as a context manager, the line is finished (its last text sent again as the final update) on
the way out, whether the run completed, failed or was interrupted, so an error message or
"interrupted" starts on a line of its own.
"""

from __future__ import annotations

import time

from ..progress import Progress, Update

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
    progress : callable or None
        Receives each line as an :class:`~cno_analysis.progress.Update`; ``None`` is silence.
    """

    def __init__(self, steps: int, robots: int = 1, progress: Progress | None = None):
        self.progress = progress
        self.enabled = progress is not None and steps > 0
        self.steps = int(steps)
        self.robots = int(robots)
        self.t0 = time.monotonic()
        self.last = -1.0
        self.pending: str | None = None   # last text sent, not yet as the final update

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
        """Show step ``k`` (sent at most every REDRAW_S seconds, and always at 0 and the
        end)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if 0 < k < self.steps and now - self.last < REDRAW_S:
            return
        self.last = now
        text = self.line(k, now)
        final = k >= self.steps
        self.pending = None if final else text
        self.progress(Update(text, final=final))

    def close(self) -> None:
        """Finish an unfinished line: its last text again, as the final update (idempotent)."""
        if self.pending is not None:
            text, self.pending = self.pending, None
            self.progress(Update(text, final=True))
