"""The ``audit`` section of ``check`` (docs/interface.md s. 2): the verdict on
:func:`cno_analysis.audit.audit_equations`, eq. 6 against eq. 7."""

from __future__ import annotations

import math

from ..audit import AuditResult, audit_equations
from ..params import Params, require_params
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["explanation", "audit_data", "section"]


def explanation(result: AuditResult) -> str:
    """What the audit found, in one sentence: which term of eq. 6 has the wrong sign."""
    if result.eq6_matches_eq7:
        return "eq. 7 is the negative gradient of eq. 6 as printed"
    terms = [name for name, s in (("attractive", result.attractive_term_sign),
                                  ("repulsive", result.repulsive_term_sign)) if s == "opposite"]
    return (f"-grad(eq. 6 as printed) differs from eq. 7 in the sign of the {' and '.join(terms)} "
            f"term (max relative error {result.eq6_max_rel_error:.3g}); the potential consistent "
            f"with eq. 7 is u(r) = c_r exp(-r^2/l_r) - c_a exp(-r^2/l_a)")


def audit_data(result: AuditResult) -> dict:
    """The ``audit`` section's JSON data (docs/interface.md s. 2)."""
    return {
        "eq6_matches_eq7": result.eq6_matches_eq7,
        "corrected_matches_eq7": result.corrected_matches_eq7,
        "attractive_term_sign": result.attractive_term_sign,
        "repulsive_term_sign": result.repulsive_term_sign,
        "eq6_max_rel_error": result.eq6_max_rel_error,
        "corrected_max_rel_error": result.corrected_max_rel_error,
        "n_samples": result.n_samples,
        "potential_used": "u(r) = c_r*exp(-r^2/l_r) - c_a*exp(-r^2/l_a)",
        "explanation": explanation(result),
    }


def section(params: Params) -> CheckSection:
    """The ``audit`` section of ``check`` (docs/interface.md s. 2): :func:`audit_equations`.

    Parameters
    ----------
    params : Params
        A whole parameter set; the audit samples ``params.potential`` among its sets.

    Returns
    -------
    CheckSection
        Key ``"audit"``; its one check ``audit.eq6_vs_eq7`` passes when the corrected potential
        reproduces eq. 7 (inconclusive when the comparison overflows).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in section(DEFAULT).checks]
    [('audit.eq6_vs_eq7', 'pass')]
    """
    params = require_params(params)
    result = audit_equations(params.potential)
    ok = result.corrected_matches_eq7
    if not (math.isfinite(result.eq6_max_rel_error)
            and math.isfinite(result.corrected_max_rel_error)):
        # e.g. c_a = c_r = 1e300: the comparison itself overflows, which proves nothing
        check = Check("audit.eq6_vs_eq7", INCONCLUSIVE,
                      "the comparison of eq. 6 and eq. 7 is not finite for this parameter set "
                      f"(max relative errors {result.eq6_max_rel_error}, "
                      f"{result.corrected_max_rel_error})")
        return CheckSection("audit", audit_data(result), [check])
    check = Check(
        "audit.eq6_vs_eq7",
        PASS if ok else FAIL,
        explanation(result) + ("; the toolkit uses that potential" if ok else
                               "; the corrected potential does NOT reproduce eq. 7"),
    )
    return CheckSection("audit", audit_data(result), [check])
