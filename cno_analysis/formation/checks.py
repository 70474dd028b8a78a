"""The ``formation`` and ``scalability`` sections of ``cno-analysis check`` (docs/interface.md s. 2).

``formation``: the equilibrium of ``formation.n_robots`` robots under the desired trajectory of
(eq. 10) with the fixed reference point ``reference.position`` (alpha1 and s_d as configured):
its minimum pair distance against 2 ``robot_radius`` (safe separation) and its stability.

``scalability``: the H-stability classification of the pair potential (``scalable`` /
``catastrophic``) with a short spacing-vs-N curve at the configured alpha1 and s_d as evidence.

A solve that does not reach its residual tolerance makes its check ``inconclusive``, never
``pass``; so does one cut short by its budget (:data:`FORMATION_BUDGET_S`,
:data:`SCALABILITY_WORK` and :data:`SCALABILITY_BUDGET_S`), with the reason in the detail.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..params import Params, require_params
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection
from . import equilibrium as eqm
from . import scalability as scl
from . import spectrum as spm
from .budget import Budget

__all__ = ["CHECK_NS", "formation_section", "scalability_section", "check_section"]

#: Robot counts of the curve ``check`` computes (kept short: ``check`` must stay quick).
CHECK_NS = (2, 5, 10, 20, 30, 50)
#: CPU budgets of the two sections (issue 11: ``check`` under 3 s median, never above 15 s for
#: n_robots <= 50, with ~1.5 s for the other analyses). A search cut short by its budget keeps
#: what it found; an unfinished solve is ``inconclusive`` with the reason. The formation search
#: normally stops on its count of work (:data:`~.search.SEARCH_WORK`, 0.8-1.6 s here), so
#: what it finds does not depend on the machine's speed; behind it, half of this budget stops it
#: on a machine about twice slower than the reference one, and the check's detail says so.
FORMATION_BUDGET_S = 4.0
#: The scalability curve stops on a count of work too (:func:`~.budget.work_done`), shared out
#: evenly over the N still to do (and over the starts of each N), so which of its points
#: converge, hence the ``scalability.curve`` status, is the same on any machine. On the 100 sets
#: of ``benchmarks/bench_check_corpus.py`` the curves that converge everywhere used at most 5600
#: units; the five that reach the count took 1.6-3.6 s here (a solve stops between iterations,
#: so a curve can overrun the count by up to a third). Behind it the CPU budget, which binds
#: only on a machine about 1.7 times slower than this one (then the detail names it).
SCALABILITY_WORK = 6000.0
SCALABILITY_BUDGET_S = 6.0
#: The smallest Hessian eigenvalue counts as resolved when one Newton step from the reported
#: equilibrium changes it by at most this fraction (the solve stops at a residual, not at the
#: exact stationary point, and a soft mode's eigenvalue moves with it).
EIGEN_RESOLUTION = 0.5
#: Above the dense size the smallest eigenvalue is not re-checked by a Newton step, so it must
#: be at least this fraction of the largest to count as positive.
LANCZOS_SEPARATION = 1e-4


def _newton_step_spectrum(eq: eqm.Equilibrium, pot, alpha1, reference):
    """Spectrum of Phi's Hessian one (projected) Newton step from ``eq.positions``, and the
    step's length: where the equilibrium would be if the solve had gone on."""
    import numpy as np

    P = eq.positions
    n = P.shape[0]
    if 2 * n > spm.DENSE_SPECTRUM_MAX:
        return None, None
    t = eqm.phi_terms(P, pot, alpha1, reference, sparse=False)
    H = t.hessian.toarray() if hasattr(t.hessian, "toarray") else np.asarray(t.hessian)
    Q = eqm.symmetry_modes(P, alpha1, reference)
    Pr = np.eye(2 * n) - Q @ Q.T
    # the symmetry modes are lifted to a large eigenvalue, so the step has no component on them
    M = Pr @ H @ Pr + (Q @ Q.T) * (1.0 + np.abs(H).sum(axis=1).max())
    step = -np.linalg.solve(M, Pr @ t.gradient)
    moved = P + step.reshape(n, 2)
    return eqm.hessian_spectrum(moved, pot, alpha1, reference), float(np.linalg.norm(step))


def classify_minimum(eq: eqm.Equilibrium, pot, alpha1, reference) -> tuple[str, str]:
    """``("strict_minimum" | "saddle" | "degenerate" | "unresolved", why)`` for a converged
    equilibrium: a negative projected eigenvalue is a saddle; a zero one (beyond the
    symmetries) leaves the second-order test undecided (degenerate); a positive smallest one
    counts only if a Newton step toward the exact equilibrium keeps it positive and within
    :data:`EIGEN_RESOLUTION` of itself (else unresolved)."""
    spec = eq.spectrum
    if spec is None:
        return "unresolved", "no spectrum"
    if spec.negative:
        return "saddle", f"{spec.negative} negative eigenvalue(s)"
    if spec.zero:
        return "degenerate", (f"{spec.zero} zero eigenvalue(s) beyond the symmetries: the "
                              "second-order test cannot decide")
    after, length = _newton_step_spectrum(eq, pot, alpha1, reference)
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


def _reference(params):
    return tuple(params.reference.position)


def formation_section(params: Params, eq: eqm.Equilibrium | None = None) -> CheckSection:
    """The ``formation`` section: spacing, stability and safe separation at ``n_robots``.

    The rest formation of (eq. 10) with the fixed reference ``reference.position``
    (:func:`~.equilibrium.solve_equilibrium` within :data:`FORMATION_BUDGET_S`), classified by its
    Hessian.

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
    f = params.formation
    pot = params.potential
    n = f.n_robots
    if eq is None:
        eq = eqm.solve_equilibrium(pot, n, f.alpha1, _reference(params), seed=params.scenario.seed,
                                   budget=Budget(FORMATION_BUDGET_S, "formation"))
    need = 2.0 * f.robot_radius
    stats = eq.spacing
    known = eq.success and n >= 2   # numbers of an unconverged solve are not reported
    # every converged descent is a formation the swarm can settle in, not only the lowest
    found = [r["min_spacing"] for r in eq.starts
             if r.get("status") == eqm.CONVERGED and r.get("min_spacing") is not None
             and not r.get("negative_eigenvalues")   # a saddle is no resting formation
             and r.get("stability") != "saddle"]
    worst_found = min(found, default=stats.min_spacing)
    # null for one robot (no pair: interface.md s. 2) and for an unconverged solve
    safe = (bool(min(stats.min_spacing, worst_found) >= need)
            if eq.success and n >= 2 else None)
    if not eq.success:
        kind, kind_why = "unresolved", "not converged"
    elif eq.kind == "on-cutoff":
        # one-sided test of the cut-off solve (multipliers strictly inside (0, J), reduced
        # Hessian on the tangent space); the KKT solve converges quadratically, so no re-check
        kind, kind_why = eq.stability, eq.stability_evidence
    else:
        kind, kind_why = classify_minimum(eq, pot, f.alpha1, _reference(params))
    resting = [m for m in eq.minima if m["stability"] != "saddle"]
    lowest = min(resting or eq.minima, key=lambda m: m["phi_continuous"], default=None)
    tightest = min(resting or eq.minima, key=lambda m: m["min_spacing"], default=None)
    data = {
        "n_robots": n,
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
        "required_spacing": need,
        "radius": stats.radius,
        "phi": eq.phi,
        "alpha1": f.alpha1,
        "sensing_distance": pot.sensing_distance,
        "reference": list(_reference(params)),
        "spectrum": eq.spectrum.to_dict() if eq.spectrum else None,
        "cutoff_pairs": [c.to_dict() for c in eq.cutoff[:20]],
        "n_cutoff_pairs": len(eq.cutoff),
        "max_cutoff_force_jump": max((c.force_jump for c in eq.cutoff), default=0.0),
        "starts": eq.starts,
        "distinct_minima": eq.distinct_minima,
        "worst_found_min_spacing": worst_found if known else None,
        "positions": eq.positions.tolist(),
        "kind": eq.kind if eq.success else None,
        "phi_continuous": eq.phi_continuous,
        "contacts": eq.contacts,
        "contact_jump": eq.contact_jump,
        "minima": eq.minima,
        "n_minima_found": len(eq.minima),
        "lowest_minimum": lowest,
        "smallest_spacing_minimum": tightest,
        "search_stopped": eq.search_stopped,
        "wall_time_s": eq.wall_time_s,
    }
    checks = []
    if not eq.success:
        checks.append(Check("formation.equilibrium", INCONCLUSIVE,
                            f"equilibrium of (eq. 10) for N = {n} not found: {eq.message}"))
        return CheckSection("formation", data, checks)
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
    verdict_txt = {"strict_minimum": "a strict local minimum of Phi",
                   "saddle": "a saddle of Phi, not a minimum",
                   "degenerate": "a degenerate stationary point (stable or not: undecided)",
                   "unresolved": "the sign of the smallest eigenvalue is not resolved at this "
                                 "residual"}[kind]
    checks.append(Check(
        "formation.equilibrium", status,
        f"N = {n}, alpha1 = {f.alpha1:g}: {where}; residual {eq.residual:.2g} "
        f"(<= {eq.tolerance:.2g}); {spec_txt}; {kind_why}; {verdict_txt}"))
    if n >= 2:
        worst = min(stats.min_spacing, worst_found)
        checks.append(Check(
            "formation.safe_separation", PASS if safe else FAIL,
            f"smallest spacing over the resting formations found, {worst:.4g}, "
            f"{'>=' if safe else '<'} 2 robot_radius = {need:.4g} at N = {n} (lowest-Phi "
            f"equilibrium {stats.min_spacing:.4g}, mean nearest-neighbour spacing "
            f"{stats.mean_nearest_spacing:.4g}; {len(found)} of {len(eq.starts)} starts "
            f"converged to resting formations, {len(resting)} distinct; search stopped: "
            f"{eq.search_stopped}; other local minima may exist)"))
    return CheckSection("formation", data, checks)


def scalability_section(params: Params, ns: Sequence[int] = CHECK_NS) -> CheckSection:
    """The ``scalability`` section: H-stability verdict and a spacing-vs-N curve.

    Parameters
    ----------
    params : Params
        A whole parameter set.
    ns : sequence of int
        Robot counts of the curve (``formation.n_robots`` is added when <= 200).

    Returns
    -------
    CheckSection
        Key ``"scalability"``; ``scalability.h_stability`` (:func:`~.scalability.h_stability`)
        and, if an N did not converge, ``scalability.curve`` (inconclusive).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> s = scalability_section(DEFAULT.replace(formation={"n_robots": 3}), ns=(2, 3))
    >>> s.data["verdict"], [(c.name, c.status) for c in s.checks]  # Fig. 5: c_r l_r < c_a l_a
    ('catastrophic', [('scalability.h_stability', 'fail')])
    """
    params = require_params(params)
    f = params.formation
    h = scl.h_stability(params.potential)
    n_list = sorted(set(ns) | {f.n_robots}) if f.n_robots <= 200 else list(ns)
    curve = scl.spacing_curve(params.potential, f.alpha1, n_list, reference=_reference(params),
                              seed=params.scenario.seed,
                              budget=Budget(SCALABILITY_BUDGET_S, "scalability curve",
                                            work=SCALABILITY_WORK))
    need = 2.0 * f.robot_radius
    unsafe_n = curve.first_unsafe(need)
    data = {"h_stable": h.h_stable, "verdict": h.verdict, **{
        k: v for k, v in h.to_dict().items() if k not in ("h_stable", "verdict")},
        "curve": curve.to_dict(), "first_unsafe_n": unsafe_n,
        "spacing_exponent": curve.exponent}
    pts = {p.n_robots: p for p in curve.points}
    small = pts[min(pts)]
    here = pts.get(f.n_robots)
    shrink = (f"; curve (one start per N, so its minimum at N = {f.n_robots} may differ from "
              f"the formation section's best of several): median nearest spacing "
              f"{small.median_nearest_spacing:.4g} at N = {small.n_robots}, "
              f"{here.median_nearest_spacing:.4g} at N = {f.n_robots}"
              if here and here.status == eqm.CONVERGED else "")
    unsafe = (f"; the first sampled N (of {', '.join(map(str, n_list))}) whose equilibrium is "
              f"below 2 robot_radius = {need:.3g}: N = {unsafe_n} (unsafe minima may exist at "
              f"smaller N)" if unsafe_n else "")
    status, verdict = scl.h_stability_status(h, params.potential.sensing_distance)
    if status == PASS:
        vacuous = (" (H-stability bounds the energy per robot from below; it does not keep "
                   "robots apart, and here they are too close from the smallest N on: see "
                   "formation.safe_separation)" if unsafe_n == min(n_list) else "")
        checks = [Check("scalability.h_stability", PASS,
                        f"H-stable: {verdict}{shrink}{unsafe}{vacuous}")]
    elif status == FAIL:
        checks = [Check("scalability.h_stability", FAIL,
                        f"catastrophic: {verdict}; the energy per robot is unbounded below, so "
                        f"spacing collapses as N grows{shrink}{unsafe}")]
    else:
        checks = [Check("scalability.h_stability", INCONCLUSIVE,
                        f"undetermined: {verdict}{shrink}{unsafe}")]
    bad = [p for p in curve.points if p.status != eqm.CONVERGED]
    if bad:
        why = "; ".join(f"N = {p.n_robots}: {p.reason}" for p in bad[:3] if p.reason)
        checks.append(Check("scalability.curve", INCONCLUSIVE,
                            f"equilibria not converged for N = {[p.n_robots for p in bad]}"
                            + (f" ({why})" if why else "")))
    return CheckSection("scalability", data, checks)


def check_section(params: Params) -> list[CheckSection]:
    """Both sections (``check`` runs them as two providers, see cno_analysis/check.py).

    Parameters
    ----------
    params : Params
        A whole parameter set.

    Returns
    -------
    list of CheckSection
        :func:`formation_section` and :func:`scalability_section`.

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [s.key for s in check_section(DEFAULT.replace(formation={"n_robots": 3}))]
    ['formation', 'scalability']
    """
    params = require_params(params)
    return [formation_section(params), scalability_section(params)]
