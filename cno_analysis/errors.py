"""Exception hierarchy of cno-analysis.

Every error the toolkit raises on purpose derives from :class:`CnoError`, so a caller can catch
the toolkit's errors without catching programming bugs. The CLI maps :class:`InputError` to exit
code 2 with a one-line message and no traceback.
"""

from __future__ import annotations

__all__ = [
    "CnoError",
    "InputError",
    "ParameterError",
    "SimulationError",
    "SolverError",
]


class CnoError(Exception):
    """Base class of all errors raised deliberately by cno-analysis."""


class InputError(CnoError, ValueError):
    """Unusable input (a file that cannot be read or parsed, a bad command-line value)."""


class ParameterError(InputError):
    """A parameter violates its rule.

    Parameters
    ----------
    field : str
        Dotted name of the field, e.g. ``"potential.l_r"``.
    value : object
        The offending value as given.
    rule : str
        The rule it breaks, phrased to follow the field name, e.g. ``"must be > 0"``.

    Examples
    --------
    >>> str(ParameterError("potential.l_r", -0.1, "must be > 0"))
    'potential.l_r: must be > 0, got -0.1'
    """

    def __init__(self, field: str, value: object, rule: str):
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field}: {rule}, got {_short_repr(value)}")


#: A value's repr longer than this is cut in messages (a 500-deep nested array is 1000
#: characters of brackets; one line must stay readable).
MAX_VALUE_REPR = 120


def _short_repr(value: object) -> str:
    try:
        text = repr(value)
    except RecursionError:
        return f"<{type(value).__name__} nested too deeply to print>"
    if len(text) <= MAX_VALUE_REPR:
        return text
    return f"{text[:MAX_VALUE_REPR - 20]}... ({len(text)} characters)"


class SolverError(CnoError, RuntimeError):
    """A numerical solver failed in a way that the caller must not mistake for a result."""


class SimulationError(CnoError, RuntimeError):
    """A simulation produced non-finite values or diverged.

    Attributes
    ----------
    step : int
        Integration step at which the problem was detected.
    robot : int
        Index of the first offending robot (-1 when not attributable).
    """

    def __init__(self, message: str, step: int = -1, robot: int = -1):
        self.step = step
        self.robot = robot
        super().__init__(message)
