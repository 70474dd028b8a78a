"""The ``formation`` section of ``cno-analysis check`` (docs/interface.md s. 2), with its
``formation.closed_loop`` check.

The equilibrium of ``formation.n_robots`` robots under the desired trajectory of (eq. 10) with the
fixed reference point ``reference.position``
(:func:`cno_analysis.formation.resting.resting_formation`): its minimum pair distance against 2 ``robot_radius`` (safe separation), its stability, and the
certificate of the coupled loop (:mod:`cno_analysis.closed_loop`).

A solve that does not reach its residual tolerance makes its check ``inconclusive``, never
``pass``; so does one cut short by its budget (:data:`FORMATION_BUDGET_S`), with the reason in
the detail.
"""

from __future__ import annotations

from ..closed_loop import local_certificate_conditions, small_gain_fallback, step_limits
from ..formation.equilibrium import Equilibrium
from ..formation.resting import RestingFormation, resting_formation
from ..params import Params, require_params
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection
from ..tracking.analysis import certified_bound

__all__ = ["FORMATION_BUDGET_S", "EIGEN_RESOLUTION", "LANCZOS_SEPARATION", "classify_minimum",
           "formation_section", "assess_closed_loop", "check_section"]

#: CPU seconds of the formation solve: the search stops on work first; this binds ~2x slower only.
FORMATION_BUDGET_S = 4.0
#: A positive smallest eigenvalue is resolved if one Newton step moves it by at most this fraction.
EIGEN_RESOLUTION = 0.5
#: Above the dense size (no Newton re-check) a positive minimum needs lambda_min >= this lambda_max.
LANCZOS_SEPARATION = 1e-4

_VERDICT_TEXT = {"strict_minimum": "a strict local minimum of Phi",
                 "saddle": "a saddle of Phi, not a minimum",
                 "degenerate": "a degenerate stationary point (stable or not: undecided)",
                 "unresolved": "the sign of the smallest eigenvalue is not resolved at this "
                               "residual"}


def classify_minimum(r: RestingFormation) -> tuple[str, str]:
    """``("strict_minimum" | "saddle" | "degenerate" | "unresolved", why)`` for a converged
    interior equilibrium: a negative projected eigenvalue is a saddle; a zero one (beyond the
    symmetries) leaves the second-order test undecided (degenerate); a positive smallest one
    counts only if a Newton step toward the exact equilibrium keeps it positive and within
    :data:`EIGEN_RESOLUTION` of itself (else unresolved)."""
    spec = r.eq.spectrum
    if spec is None:
        return "unresolved", "no spectrum"
    if spec.negative:
        return "saddle", f"{spec.negative} negative eigenvalue(s)"
    if spec.zero:
        return "degenerate", (f"{spec.zero} zero eigenvalue(s) beyond the symmetries: the "
                              "second-order test cannot decide")
    after, length = r.newton_spectrum, r.newton_step
    if after is None:
        # Lanczos: no Newton re-check; accept only an eigenvalue well away from zero
        ok = spec.min_eigenvalue >= LANCZOS_SEPARATION * spec.max_eigenvalue
        return ("strict_minimum" if ok else "unresolved"), (
            f"smallest eigenvalue {spec.min_eigenvalue:.3g} (Lanczos, not re-checked) "
            f"{'>=' if ok else '<'} {LANCZOS_SEPARATION:g} lambda_max")
    lam, lam2 = spec.min_eigenvalue, after.min_eigenvalue
    ok = (after.negative == 0 and after.zero == 0
          and abs(lam2 - lam) <= EIGEN_RESOLUTION * lam)
    why = (f"one Newton step ({length:.2g}) toward the exact equilibrium moves the smallest "
           f"eigenvalue from {lam:.3g} to {lam2:.3g}")
    return ("strict_minimum" if ok else "unresolved"), why


def _stability(r: RestingFormation) -> tuple[str, str]:
    """The kind of rest point and why: the cut-off solve's one-sided test, else the Hessian's."""
    if not r.eq.success:
        return "unresolved", "not converged"
    if r.eq.kind == "on-cutoff":
        # reduced Hessian on the tangent space; the KKT solve converges quadratically: no re-check
        return r.eq.stability, r.eq.stability_evidence
    return classify_minimum(r)


def _formation_data(params: Params, r: RestingFormation, kind: str, kind_why: str,
                    safe: bool | None) -> dict:
    """The ``formation`` section's JSON data (docs/interface.md s. 2)."""
    f, pot, eq = params.formation, params.potential, r.eq
    stats = eq.spacing
    known = eq.success and f.n_robots >= 2   # numbers of an unconverged solve are not reported
    return {
        "n_robots": f.n_robots,
        "min_spacing": stats.min_spacing if known else None,
        "mean_nearest_spacing": stats.mean_nearest_spacing if known else None,
        "stable": kind == "strict_minimum",
        "stability": kind,
        "stability_evidence": kind_why,
        "safe_separation": safe,
        "status": eq.status,
        "residual": eq.residual,
        "residual_tolerance": eq.tolerance,
        "median_nearest_spacing": stats.median_nearest_spacing if known else None,
        "required_spacing": r.required_spacing,
        "radius": stats.radius,
        "phi": eq.phi,
        "alpha1": f.alpha1,
        "sensing_distance": pot.sensing_distance,
        "reference": list(tuple(params.reference.position)),
        "spectrum": eq.spectrum.to_dict() if eq.spectrum else None,
        "cutoff_pairs": [c.to_dict() for c in eq.cutoff[:20]],
        "n_cutoff_pairs": len(eq.cutoff),
        "max_cutoff_force_jump": max((c.force_jump for c in eq.cutoff), default=0.0),
        "starts": eq.starts,
        "distinct_minima": eq.distinct_minima,
        "worst_found_min_spacing": r.worst_found if known else None,
        "positions": eq.positions.tolist(),
        "kind": eq.kind if eq.success else None,
        "phi_continuous": eq.phi_continuous,
        "contacts": eq.contacts,
        "contact_jump": eq.contact_jump,
        "minima": eq.minima,
        "n_minima_found": len(eq.minima),
        "lowest_minimum": r.lowest,
        "smallest_spacing_minimum": r.tightest,
        "search_stopped": eq.search_stopped,
        "search_truncated": eq.search_truncated,
        "wall_time_s": eq.wall_time_s,
    }


def _equilibrium_check(params: Params, r: RestingFormation, kind: str, kind_why: str) -> Check:
    """``formation.equilibrium``: pass for a strict local minimum, fail for a saddle."""
    f, pot, eq = params.formation, params.potential, r.eq
    spec = eq.spectrum
    what = ("Lagrangian Hessian on the cut-off tangent space" if eq.kind == "on-cutoff"
            else "Hessian of Phi")
    spec_txt = (f"{what}: {spec.negative} negative, {spec.zero} zero, {spec.positive} "
                f"positive eigenvalues after projecting {spec.projected} mode(s); "
                f"smallest {spec.min_eigenvalue:.3g}") if spec else "no spectrum"
    where = (f"{len(eq.contacts)} pair(s) rest exactly on the cut-off s_d = "
             f"{pot.sensing_distance:g} (kind on-cutoff)" if eq.kind == "on-cutoff"
             else "no pair on the cut-off (kind interior)")
    status = {"strict_minimum": PASS, "saddle": FAIL}.get(kind, INCONCLUSIVE)
    return Check(
        "formation.equilibrium", status,
        f"N = {f.n_robots}, alpha1 = {f.alpha1:g}: {where}; residual {eq.residual:.2g} "
        f"(<= {eq.tolerance:.2g}); {spec_txt}; {kind_why}; {_VERDICT_TEXT[kind]}")


def _separation_check(params: Params, r: RestingFormation, safe: bool | None) -> Check:
    """``formation.safe_separation``: the smallest resting spacing found >= 2 robot_radius."""
    eq, n, need = r.eq, params.formation.n_robots, r.required_spacing
    stats = eq.spacing
    worst = min(stats.min_spacing, r.worst_found)
    status = PASS if safe else FAIL
    cut_short = ""
    if safe and eq.search_truncated:
        # a search that ran out of work or time before its stop rule is no evidence that no
        # tighter rest formation exists (issue 25: a pass on 9 starts missed a 0.086 minimum)
        status = INCONCLUSIVE
        cut_short = ("; the search stopped on its budget before its stop rule (patience or "
                     "max starts), so a tighter rest formation may exist: not passed")
    return Check(
        "formation.safe_separation", status,
        f"smallest spacing over the resting formations found, {worst:.4g}, "
        f"{'>=' if safe else '<'} 2 robot_radius = {need:.4g} at N = {n} (lowest-Phi "
        f"equilibrium {stats.min_spacing:.4g}, mean nearest-neighbour spacing "
        f"{stats.mean_nearest_spacing:.4g}; {len(r.found)} of {len(eq.starts)} starts "
        f"converged to resting formations, {len(r.resting)} distinct; search stopped: "
        f"{eq.search_stopped}; other local minima may exist){cut_short}")


def formation_section(params: Params, eq: Equilibrium | None = None) -> CheckSection:
    """The ``formation`` section: spacing, stability and safe separation at ``n_robots``.

    The rest formation of (eq. 10) with the fixed reference ``reference.position``
    (:func:`~cno_analysis.formation.resting.resting_formation` within
    :data:`FORMATION_BUDGET_S`), classified by its Hessian.

    Parameters
    ----------
    params : Params
        A whole parameter set (``potential``, ``formation``, ``reference``, ``scenario.seed``).
    eq : Equilibrium, optional
        The equilibrium when the caller has solved it already.

    Returns
    -------
    CheckSection
        Key ``"formation"``; checks ``formation.equilibrium`` and ``formation.safe_separation``
        (min spacing >= 2 robot_radius).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> s = formation_section(DEFAULT.replace(formation={"n_robots": 3}))
    >>> [(c.name, c.status) for c in s.checks]
    [('formation.equilibrium', 'pass'), ('formation.safe_separation', 'pass')]
    """
    params = require_params(params)
    n = params.formation.n_robots
    r = resting_formation(params, eq, budget_s=FORMATION_BUDGET_S)
    eq = r.eq
    # null for one robot (no pair: interface.md s. 2) and for an unconverged solve
    safe = (bool(min(eq.spacing.min_spacing, r.worst_found) >= r.required_spacing)
            if eq.success and n >= 2 else None)
    kind, kind_why = _stability(r)
    data = _formation_data(params, r, kind, kind_why, safe)
    if not eq.success:
        return CheckSection("formation", data, [Check(
            "formation.equilibrium", INCONCLUSIVE,
            f"equilibrium of (eq. 10) for N = {n} not found: {eq.message}")])
    checks = [_equilibrium_check(params, r, kind, kind_why)]
    if n >= 2:
        checks.append(_separation_check(params, r, safe))
    return CheckSection("formation", data, checks)


def _local_certificate(params, formation_data: dict, info: dict) -> Check:
    """``formation.closed_loop`` when the local certificate's conditions hold (info is filled)."""
    W = params.reference.max_speed
    gamma = params.tracking.gamma
    if not formation_data.get("stable", False):
        info["method"] = None
        if formation_data.get("stability") == "saddle":
            return Check("formation.closed_loop", FAIL,
                         "the formation equilibrium is a saddle of Phi, so the coupled loop (a "
                         "gradient flow of Phi once headings align) leaves it")
        return Check("formation.closed_loop", INCONCLUSIVE,
                     "no local certificate: the formation equilibrium is not a resolved strict "
                     "local minimum of Phi (" + str(formation_data.get("stability_evidence"))
                     + "); a degenerate minimum may still be stable, but not asymptotically "
                       "by this argument")
    spec = formation_data.get("spectrum") or {}
    bound = certified_bound(params.tracking, W)
    if bound.status != PASS:
        info["method"] = None
        return Check("formation.closed_loop", INCONCLUSIVE,
                     f"the local certificate needs the single-robot tracking bound, which "
                     f"is not proved: {bound.message}")
    info.update(method="local: gradient flow of Phi + rigid translation",
                tracking_bound=bound.d, min_hessian_eigenvalue=spec.get("min_eigenvalue"),
                transverse_rate=(gamma * params.formation.alpha1 * spec["min_eigenvalue"]
                                 if spec.get("min_eigenvalue") is not None else None))
    rate = info["transverse_rate"]
    rate_txt = f", transverse rate gamma alpha1 lambda_min = {rate:.3g}" if rate else ""
    return Check(
        "formation.closed_loop", PASS,
        f"locally asymptotically stable: with exact feed-forward the equilibrium formation "
        f"translates rigidly behind P_r with every rho_i -> at most the certified "
        f"d = {bound.d:.4g} for |dP_r/dt| <= {W:g} (W/gamma = {W / gamma:.4g} while no "
        f"pass-through happens), and attracts nearby formations (Hessian of Phi positive "
        f"definite modulo the rotation about P_r{rate_txt}); local, not global")


def assess_closed_loop(params, formation_data: dict) -> tuple[Check, dict]:
    """The ``formation.closed_loop`` check and its evidence, from the ``formation`` section's
    data: the local certificate when its conditions hold, else the small-gain condition."""
    reasons = local_certificate_conditions(params, formation_data)
    info: dict = {"max_speed": params.reference.max_speed, "local_conditions_unmet": reasons}
    info.update(step_limits(params, formation_data))
    if not reasons:
        return _local_certificate(params, formation_data, info), info
    _, sg = small_gain_fallback(params)
    if sg is not None:
        info["small_gain"] = sg.to_dict()
        if sg.holds:
            info.update(method="small gain", tracking_bound=sg.d)
            return Check("formation.closed_loop", PASS,
                         f"small-gain condition holds: loop gain {sg.loop_gain:.3g} < 1, "
                         f"lim sup rho_i <= {sg.d:.4g}"), info
        gain_txt = f"; small-gain loop gain {sg.loop_gain:.4g} >= 1"
    else:
        gain_txt = "; no small-gain bound applies (no certified single-robot gain)"
    info["method"] = None
    return Check("formation.closed_loop", INCONCLUSIVE,
                 "no certificate for the coupled formation loop: the local certificate does not "
                 "apply (" + "; ".join(reasons) + ")" + gain_txt), info


def check_section(params: Params) -> CheckSection:
    """The ``formation`` section with the ``formation.closed_loop`` check added.

    Parameters
    ----------
    params : Params
        A whole parameter set.

    Returns
    -------
    CheckSection
        :func:`formation_section`, its data with ``closed_loop`` (:func:`assess_closed_loop`).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.
    """
    section = formation_section(params)
    check, info = assess_closed_loop(params, section.data)
    section.data["closed_loop"] = info
    section.checks.append(check)
    return section
