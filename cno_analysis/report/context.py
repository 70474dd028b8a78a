"""What the report's section builders share: the :class:`Context` of one report, and
:func:`fmt` for the numbers they print."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..check import CheckResult

__all__ = ["Context", "fmt"]


def fmt(x, digits: int = 4) -> str:
    """``x`` as the report prints it: n/a, yes / no, an integer, ``digits`` significant digits."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
        return f"{x:.{digits}g}"
    return str(x)


class Context:
    """What the section builders share: the parameters, the check, the figures made so far."""

    def __init__(self, params, check: CheckResult, progress):
        self.params = params
        self.check = check
        self.checks = check.to_dict()
        self.figures: dict[str, bytes] = {}
        self.captions: dict[str, str] = {}
        self.progress = progress
        self.cache: dict[str, Any] = {}

    def figure(self, name: str, fig, caption: str) -> str:
        from . import figures as figs

        self.figures[name] = figs.to_png(fig)
        self.captions[name] = caption
        return name

    def say(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)
