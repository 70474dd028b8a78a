"""Value rules of a parameter field: each returns the value or raises a
:class:`~cno_analysis.errors.ParameterError` naming the field, the value and the rule
(docs/interface.md s. 1)."""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any

from ..errors import ParameterError
from .sections import COORDINATE_BOUND


def suggest(name: str, choices: list[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or an empty string."""
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def number(fq: str, v: Any, *, allow_inf: bool = False) -> float:
    """A real number, not NaN (infinite only with ``allow_inf``)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(fq, v, "must be a number")
    x = float(v)
    if math.isnan(x):
        raise ParameterError(fq, v, "must not be NaN")
    if math.isinf(x) and not allow_inf:
        raise ParameterError(fq, v, "must be finite")
    return x


def positive(fq: str, v: Any, *, allow_inf: bool = False) -> float:
    """A number > 0."""
    x = number(fq, v, allow_inf=allow_inf)
    if not x > 0:
        raise ParameterError(fq, v, "must be > 0")
    return x


def nonnegative(fq: str, v: Any) -> float:
    """A finite number >= 0."""
    x = number(fq, v)
    if not x >= 0:
        raise ParameterError(fq, v, "must be >= 0")
    return x


def integer(fq: str, v: Any, minimum: int, maximum: int | None = None) -> int:
    """An integer (not a bool) in ``[minimum, maximum]``."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise ParameterError(fq, v, "must be an integer")
    if v < minimum:
        raise ParameterError(fq, v, f"must be >= {minimum}")
    if maximum is not None and v > maximum:
        raise ParameterError(fq, v, f"must be <= {maximum}")
    return int(v)


def choice(fq: str, v: Any, choices: tuple[str, ...]) -> str:
    """One of the strings ``choices``."""
    if not isinstance(v, str) or v not in choices:
        listed = ", ".join(f'"{c}"' for c in choices)
        hint = suggest(v, list(choices)) if isinstance(v, str) else ""
        raise ParameterError(fq, v, f"must be one of {listed}{hint}")
    return v


def boolean(fq: str, v: Any) -> bool:
    """``true`` or ``false``."""
    if not isinstance(v, bool):
        raise ParameterError(fq, v, "must be true or false")
    return v


def vector(fq: str, v: Any, n: int) -> tuple[float, ...]:
    """A list of ``n`` finite numbers."""
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ParameterError(fq, v, f"must be a list of {n} numbers")
    return tuple(number(f"{fq}[{i}]", x) for i, x in enumerate(v))


def vector_list(fq: str, v: Any, n: int, minimum: int) -> tuple[tuple[float, ...], ...]:
    """A list of at least ``minimum`` vectors of ``n`` numbers."""
    if not isinstance(v, (list, tuple)):
        raise ParameterError(fq, v, f"must be a list of [{n} numbers] entries")
    if len(v) < minimum:
        raise ParameterError(fq, v, f"must have at least {minimum} "
                                    f"{'entry' if minimum == 1 else 'entries'}")
    return tuple(vector(f"{fq}[{i}]", row, n) for i, row in enumerate(v))


def point(fq: str, v: Any) -> tuple[float, float]:
    """A position: both coordinates within +-COORDINATE_BOUND, like scenario.initial_state
    (the simulator declares divergence beyond it; the analyses would be told a point at 1e300)."""
    xy = vector(fq, v, 2)
    if max(abs(xy[0]), abs(xy[1])) > COORDINATE_BOUND:
        raise ParameterError(fq, list(v), f"x and y must lie within +-{COORDINATE_BOUND:g}")
    return xy


def bounded(fq: str, x: float) -> float:
    """``x`` if ``|x| <= COORDINATE_BOUND``."""
    if abs(x) > COORDINATE_BOUND:
        raise ParameterError(fq, x, f"must be at most {COORDINATE_BOUND:g}")
    return x


def check_keys(section: str, given: dict, cls: type) -> None:
    """Refuse a key of ``[section]`` that is not a field of ``cls``."""
    names = [f.name for f in dataclasses.fields(cls)]
    for key in given:
        if key not in names:
            raise ParameterError(f"{section}.{key}", given[key],
                                 f"is not a known key of [{section}]{suggest(key, names)}")
