"""Theorem 1's printed condition against the one derived from the pair energy u (eq. 6-7).

Printed: l_a > l_r and (c_r l_a / (c_a l_r))^(l_a/l_r) > 1; derived: the pair equilibrium exists
and is stable, l_a > l_r and c_r l_a > c_a l_r. They are equivalent (the exponent l_a/l_r is
positive and changes nothing; ``proofs/theorem1.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..model import symbolic as sym
from ..params import PotentialParams, require_section
from .analysis import PairAnalysis, analyse_pair
from .closed_form import log_ratio

__all__ = ["Theorem1Result", "theorem1"]


@dataclass(frozen=True)
class Theorem1Result:
    """Theorem 1's printed condition against the derived one.

    ``printed``: l_a > l_r and (c_r l_a / (c_a l_r))^(l_a/l_r) > 1, evaluated as
    (l_a/l_r) ln(c_r l_a/(c_a l_r)) > 0 (the same inequality, immune to overflow).
    ``derived``: a pair equilibrium exists and is stable, l_a > l_r and c_r l_a > c_a l_r.
    ``claim_holds_for_pair``: derived and sensed (r* < s_d); the theorem omits the cut-off.
    """

    printed: bool
    derived: bool
    sensed: bool

    @property
    def claim_holds_for_pair(self) -> bool:
        return self.derived and self.sensed


def theorem1(potential: PotentialParams, pair: PairAnalysis | None = None) -> Theorem1Result:
    """Evaluate Theorem 1's printed condition and the exact condition derived from u.

    Printed: l_a > l_r and (c_r l_a / (c_a l_r))^(l_a/l_r) > 1; derived: the pair equilibrium
    of :func:`analyse_pair` exists and is stable (l_a > l_r and c_r l_a > c_a l_r).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section.
    pair : PairAnalysis, optional
        :func:`analyse_pair` of the same section, when the caller has it already.

    Returns
    -------
    Theorem1Result
        ``printed``, ``derived``, ``sensed`` (r* < s_d: the theorem ignores the cut-off).

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> theorem1(DEFAULT.potential)
    Theorem1Result(printed=True, derived=True, sensed=True)
    >>> theorem1(DEFAULT.replace(potential={"l_r": 2.0, "l_a": 1.0}).potential).derived
    False
    """
    require_section(potential, "potential")
    c_a, l_a, c_r, l_r = sym.potential_vector(potential)
    # (l_a / l_r) ln(c_r l_a / (c_a l_r)) > 0 with l_a / l_r > 0: the sign of the logarithm
    printed = l_a > l_r and log_ratio(c_a, l_a, c_r, l_r) > 0
    pair = pair or analyse_pair(potential)
    return Theorem1Result(printed=printed, derived=pair.exists and pair.stable,
                          sensed=pair.sensed_at_equilibrium)
