"""The ``formation`` and ``scalability`` sections of ``cno-analysis check`` (CONTRACT.md s. 2).

``formation``: the equilibrium of ``formation.n_robots`` robots under the desired trajectory of
(eq. 10) with the fixed reference point ``reference.position`` (alpha1 and s_d as configured):
its minimum pair distance against 2 ``robot_radius`` (safe separation) and its stability.

``scalability``: the H-stability classification of the pair potential (``scalable`` /
``catastrophic``) with a short spacing-vs-N curve at the configured alpha1 and s_d as evidence.

A solve that does not reach its residual tolerance makes its check ``inconclusive``, never
``pass``.
"""

from __future__ import annotations

import math

from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection
from . import equilibrium as eqm
from . import scalability as scl

__all__ = ["CHECK_NS", "formation_section", "scalability_section", "check_section"]

#: Robot counts of the curve ``check`` computes (kept short: ``check`` must stay quick).
CHECK_NS = (2, 5, 10, 20, 30, 50)


def _reference(params):
    return tuple(params.reference.position)


def formation_section(params, eq: eqm.Equilibrium | None = None) -> CheckSection:
    """The ``formation`` section: spacing, stability and safe separation at ``n_robots``."""
    f = params.formation
    pot = params.potential
    n = f.n_robots
    if eq is None:
        eq = eqm.solve_equilibrium(pot, n, f.alpha1, _reference(params), seed=params.scenario.seed)
    need = 2.0 * f.robot_radius
    stats = eq.spacing
    safe = bool(n < 2 or stats.min_spacing >= need)
    data = {
        "n_robots": n,
        "min_spacing": stats.min_spacing if n >= 2 else None,
        "mean_nearest_spacing": stats.mean_nearest_spacing if n >= 2 else None,
        "stable": eq.stable,
        "safe_separation": safe,
        "status": eq.status,
        "residual": eq.residual,
        "residual_tolerance": eq.tolerance,
        "median_nearest_spacing": stats.median_nearest_spacing if n >= 2 else None,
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
        "positions": eq.positions.tolist(),
    }
    checks = []
    if not eq.success:
        checks.append(Check("formation.equilibrium", INCONCLUSIVE,
                            f"equilibrium of (eq. 10) for N = {n} not found: {eq.message}"))
        return CheckSection("formation", data, checks)
    spec = eq.spectrum
    spec_txt = (f"Hessian of Phi: {spec.negative} negative, {spec.zero} zero, {spec.positive} "
                f"positive eigenvalues after projecting {spec.projected} symmetry mode(s); "
                f"smallest {spec.min_eigenvalue:.3g}") if spec else "no spectrum"
    checks.append(Check(
        "formation.equilibrium", PASS if eq.stable else FAIL,
        f"N = {n}, alpha1 = {f.alpha1:g}: ||grad Phi||_inf = {eq.residual:.2g} "
        f"(<= {eq.tolerance:.2g}); {spec_txt}; "
        + ("a strict local minimum of Phi" if eq.stable else "not a strict local minimum")))
    if n >= 2:
        checks.append(Check(
            "formation.safe_separation", PASS if safe else FAIL,
            f"predicted minimum spacing {stats.min_spacing:.4g} "
            f"{'>=' if safe else '<'} 2 robot_radius = {need:.4g} at N = {n} "
            f"(mean nearest-neighbour spacing {stats.mean_nearest_spacing:.4g})"))
    return CheckSection("formation", data, checks)


def scalability_section(params, ns=CHECK_NS) -> CheckSection:
    """The ``scalability`` section: H-stability verdict and a spacing-vs-N curve."""
    f = params.formation
    h = scl.h_stability(params.potential)
    n_list = sorted(set(ns) | {f.n_robots}) if f.n_robots <= 200 else list(ns)
    curve = scl.spacing_curve(params.potential, f.alpha1, n_list, reference=_reference(params),
                              seed=params.scenario.seed)
    need = 2.0 * f.robot_radius
    unsafe_n = curve.first_unsafe(need)
    data = {"h_stable": h.h_stable, "verdict": h.verdict, **{
        k: v for k, v in h.to_dict().items() if k not in ("h_stable", "verdict")},
        "curve": curve.to_dict(), "first_unsafe_n": unsafe_n,
        "spacing_exponent": curve.exponent}
    pts = {p.n_robots: p for p in curve.points}
    small = pts[min(pts)]
    here = pts.get(f.n_robots)
    shrink = (f"; median nearest spacing {small.median_nearest_spacing:.4g} at N = "
              f"{small.n_robots}, {here.median_nearest_spacing:.4g} at N = {f.n_robots}"
              if here and here.status == eqm.CONVERGED else "")
    unsafe = (f"; below 2 robot_radius = {need:.3g} from N = {unsafe_n}" if unsafe_n else "")
    if h.h_stable:
        checks = [Check("scalability.h_stability", PASS,
                        f"H-stable ({h.case}): {h.reason}{shrink}{unsafe}")]
    else:
        checks = [Check("scalability.h_stability", FAIL,
                        f"catastrophic ({h.case}): {h.reason}; the energy per robot is "
                        f"unbounded below, so spacing collapses as N grows{shrink}{unsafe}")]
    bad = [p.n_robots for p in curve.points if p.status != eqm.CONVERGED]
    if bad:
        checks.append(Check("scalability.curve", INCONCLUSIVE,
                            f"equilibria not converged for N = {bad}"))
    return CheckSection("scalability", data, checks)


def check_section(params) -> list[CheckSection]:
    """Both sections (``check`` runs them as two providers, see cno_analysis/check.py)."""
    return [formation_section(params), scalability_section(params)]
