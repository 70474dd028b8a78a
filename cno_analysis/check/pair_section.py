"""The ``pair`` and ``theorem1`` sections of ``check`` (docs/interface.md s. 2): the verdicts on
:func:`cno_analysis.pair.analyse_pair` and :func:`cno_analysis.pair.theorem1`."""

from __future__ import annotations

import math

from ..pair import PairAnalysis, Theorem1Result, analyse_pair, theorem1
from ..params import Params, require_params
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["SPACING_RTOL", "pair_data", "theorem1_data", "pair_section", "theorem1_section"]

#: Required agreement between the closed form and the rootfinder (issue 2: 1e-9 relative).
SPACING_RTOL = 1e-9


def pair_data(p: PairAnalysis) -> dict:
    """The ``pair`` section's JSON data (docs/interface.md s. 2) from :func:`analyse_pair`."""
    return {
        "exists": p.exists,
        "spacing": p.spacing,
        "stable": p.stable,
        "stability": p.stability,
        "hessian_eigenvalues": p.hessian_eigenvalues,
        "sensed_at_equilibrium": p.sensed_at_equilibrium,
        "closed_form_spacing": p.closed_form_spacing,
        "spacing_rel_error": p.spacing_rel_error,
        "rootfinder_status": p.rootfinder_status,
        "cutoff_force_jump": p.cutoff_force_jump,
        "max_force": p.max_force,
        "equilibrium_energy": p.equilibrium_energy,
    }


def theorem1_data(t: Theorem1Result) -> dict:
    """The ``theorem1`` section's JSON data (docs/interface.md s. 2) from :func:`theorem1`."""
    return {
        "printed": t.printed,
        "derived": t.derived,
        "equivalent": "proved: x^(l_a/l_r) > 1 <=> ln x > 0 since l_a/l_r > 0 (proofs/theorem1.md)",
        "sensed_at_equilibrium": t.sensed,
        "claim_holds_for_pair": t.claim_holds_for_pair,
        "caveats": [
            "the condition ignores the sensing cut-off: a neighbour at r* is felt only if r* < s_d",
            "with more than one neighbour the distances are not r*: they follow the N-robot "
            "equilibrium of (eq. 10) (see the formation section)",
        ],
    }


def _undecided_check(p: PairAnalysis) -> Check | None:
    """``pair.rootfinder`` inconclusive when the numbers cannot say whether r* exists."""
    if p.rootfinder_status == "failed":
        return Check("pair.rootfinder", INCONCLUSIVE, p.rootfinder_message)
    if (p.closed_form_spacing is None) != (p.spacing is None):
        return Check("pair.rootfinder", INCONCLUSIVE,
                     f"closed form r* = {p.closed_form_spacing!r} but rootfinder: "
                     f"{p.rootfinder_message}; existence is undecided numerically")
    return None


def _agreement_check(p: PairAnalysis) -> Check:
    """``pair.rootfinder``: the rootfinder's r* against the closed form (:data:`SPACING_RTOL`)."""
    agree = p.spacing_rel_error is not None and p.spacing_rel_error <= SPACING_RTOL
    return Check(
        "pair.rootfinder", PASS if agree else INCONCLUSIVE,
        f"CasADi rootfinder r* = {p.spacing:.12g}, closed form {p.closed_form_spacing!r}, "
        f"relative difference {p.spacing_rel_error!r} (required <= {SPACING_RTOL:g})")


def _equilibrium_checks(p: PairAnalysis, sensing_distance: float) -> list[Check]:
    """``pair.equilibrium`` (the sign of u''(r*)) and ``pair.sensed`` (r* < s_d)."""
    if not p.exists:
        return [Check("pair.equilibrium", FAIL,
                      "no equilibrium spacing: u'(r) = 0 has no root r > 0 "
                      f"({p.rootfinder_message})")]
    radial, tangential = p.hessian_eigenvalues
    status, verdict = {
        "strict_minimum": (PASS, "stable"),
        "maximum": (FAIL, "unstable: a maximum of the pair energy"),
    }.get(p.stability, (INCONCLUSIVE, "stability unresolved numerically"))
    equilibrium = Check(
        "pair.equilibrium", status,
        f"r* = {p.spacing:.6g}; Hessian eigenvalues radial {radial:.6g}, tangential "
        f"{tangential:.3g} (rotation of the pair, neutral); {verdict} "
        f"({p.stability_evidence})")
    jump = (f"; the force jumps from {p.cutoff_force_jump:.3g} to 0 at s_d "
            f"({p.cutoff_force_jump / p.max_force:.2%} of the peak force)"
            if math.isfinite(sensing_distance) else "")
    sensed = Check(
        "pair.sensed", PASS if p.sensed_at_equilibrium else FAIL,
        f"r* = {p.spacing:.6g} {'<' if p.sensed_at_equilibrium else '>='} s_d = "
        f"{sensing_distance:g}{jump}")
    return [equilibrium, sensed]


def pair_section(params: Params) -> CheckSection:
    """The ``pair`` section of ``check`` (docs/interface.md s. 2): r* two ways, its stability, its
    sensing (eq. 6-7).

    Parameters
    ----------
    params : Params
        A whole parameter set; the analysis reads ``params.potential``.

    Returns
    -------
    CheckSection
        Key ``"pair"``: the section's JSON data and its checks (docs/interface.md s. 2).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in pair_section(DEFAULT).checks]
    [('pair.rootfinder', 'pass'), ('pair.equilibrium', 'pass'), ('pair.sensed', 'pass')]
    """
    params = require_params(params)
    p = analyse_pair(params.potential)
    undecided = _undecided_check(p)
    if undecided is not None:
        return CheckSection("pair", pair_data(p), [undecided])
    checks = [_agreement_check(p)] if p.exists else []
    checks.extend(_equilibrium_checks(p, params.potential.sensing_distance))
    return CheckSection("pair", pair_data(p), checks)


def theorem1_section(params: Params) -> CheckSection:
    """The ``theorem1`` section of ``check`` (docs/interface.md s. 2): :func:`theorem1`.

    Parameters
    ----------
    params : Params
        A whole parameter set; the analysis reads ``params.potential``.

    Returns
    -------
    CheckSection
        Key ``"theorem1"``: the section's JSON data and its checks (docs/interface.md s. 2).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in theorem1_section(DEFAULT).checks]
    [('theorem1.condition', 'pass')]
    """
    params = require_params(params)
    t = theorem1(params.potential)
    if t.printed != t.derived:  # proved impossible; reaching it means a numerical fault
        status, detail = INCONCLUSIVE, "printed and derived conditions disagree (numerical fault)"
    elif t.printed:
        status, detail = PASS, "l_a > l_r and c_r l_a > c_a l_r: Theorem 1's condition holds"
    else:
        status, detail = FAIL, "Theorem 1's condition fails: no stable pair spacing"
    return CheckSection("theorem1", theorem1_data(t), [Check("theorem1.condition", status, detail)])
