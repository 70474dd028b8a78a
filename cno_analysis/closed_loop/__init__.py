"""The coupled formation loop of (eq. 4, 10): robots track points that move with the robots.

Two certificates, either of which settles the ``formation.closed_loop`` check:

1. **Local certificate: gradient flow and rigid translation** (proofs/formation.md s. 7). With
   exact feed-forward, dphi_i(t) = dphi_i(0) e^{-kt} (proofs/tracking.md), and in co-moving
   coordinates Q_i = P_i - P_r the positions obey

       Q' = -gamma alpha1 M(t) grad Phi(Q) - 1 (x) dP_r/dt,     M(t) = diag(cos dphi_i R(-dphi_i)) -> I,

   Phi(Q) = sum |Q_i|^2/(2 alpha1) + 1/2 sum_{i != j} u(|Q_i - Q_j|). The internal forces are
   translation invariant, so Q_i = Q_i* + e(t) with e' = -gamma e - dP_r/dt is an *exact*
   solution once the headings are aligned: the equilibrium formation translates rigidly and
   every robot's error is that of one robot chasing a target of speed |dP_r/dt| <= W, so
   rho_i -> at most the certified single-robot d (which covers targets that reverse through
   the robot; W/gamma only while no pass happens). Transverse
   to it the linearisation is -gamma alpha1 H, H the Hessian of Phi at Q*, so a strict local
   minimum (H positive definite after projecting the rotation about P_r) makes that motion
   locally exponentially attractive (M(t) - I decays exponentially). Conditions: exact
   feed-forward, continuous unsaturated control, no obstacles, no leader, and no sensed pair
   within the cut-off band (there F jumps and the linearisation does not hold).
2. **Small gain** (:mod:`cno_analysis.tracking.coupled`, proofs/tracking.md s. 7): global under
   its assumptions, but far from met for formations that keep safe separation.

Neither applying is ``inconclusive``, never ``pass``.
"""

from __future__ import annotations

import math

from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["RK4_REAL_STABILITY", "step_limits", "rk4_limit", "local_certificate_conditions",
           "assess_closed_loop", "check_section"]


def local_certificate_conditions(params, formation_data: dict) -> list[str]:
    """Reasons the local certificate does not apply (empty when it does)."""
    tr = params.tracking
    reasons = []
    if tr.feedforward != "exact":
        reasons.append("feed-forward 'none': the headings do not decouple (dphi' != -k dphi)")
    if math.isfinite(tr.v_max) or math.isfinite(tr.w_max):
        reasons.append("v_max / w_max saturate the law")
    if tr.sample_period > 0:
        reasons.append(f"sampled control (sample_period = {tr.sample_period:g})")
    if params.obstacles:
        reasons.append("obstacles switch the obstacle term of (eq. 10) on")
    if params.leader.enabled:
        reasons.append("leader following changes the reference of the followers")
    if formation_data.get("status") != "converged":
        reasons.append("the formation equilibrium did not converge")
    if formation_data.get("n_cutoff_pairs", 0):
        reasons.append(f"{formation_data['n_cutoff_pairs']} sensed pair(s) within 5% of s_d, "
                       "where the force jumps")
    return reasons


#: RK4's stability interval on the negative real axis: |1 + z + z^2/2 + z^3/6 + z^4/24| <= 1
#: for z in [-2.7853, 0].
RK4_REAL_STABILITY = 2.785293563405282


def step_limits(params, formation_data: dict) -> dict:
    """The largest RK4 step that integrates the formation's stiffest mode stably.

    On the aligned manifold (exact feed-forward, dphi = 0) the positions near the equilibrium
    obey Q' = -gamma alpha1 H Q, H the Hessian of Phi, so the fastest mode decays at
    a = gamma alpha1 lambda_max; RK4 with step dt is stable on it iff a dt < 2.7853. A larger
    ``scenario.dt`` makes the *simulation* of this parameter set wrong near the equilibrium
    (errors stop converging), whatever the controller does. ``None`` when the spectrum is
    unknown.
    """
    spec = formation_data.get("spectrum") or {}
    return rk4_limit(params, spec.get("max_eigenvalue"))


def rk4_limit(params, lambda_max: float | None) -> dict:
    """``lambda_max`` of Phi's Hessian -> the stiffest formation rate a = gamma alpha1
    lambda_max and RK4's step limit 2.7853 / a (see :func:`step_limits`); ``None`` entries when
    lambda_max is unknown or not positive."""
    if lambda_max is None or not lambda_max > 0:
        return {"lambda_max": lambda_max, "stiffest_rate": None, "rk4_dt_limit": None}
    a = params.tracking.gamma * params.formation.alpha1 * lambda_max
    return {"lambda_max": lambda_max, "stiffest_rate": a, "rk4_dt_limit": RK4_REAL_STABILITY / a}


def assess_closed_loop(params, formation_data: dict) -> tuple[Check, dict]:
    """The ``formation.closed_loop`` check and its evidence."""
    W = params.reference.max_speed
    gamma = params.tracking.gamma
    reasons = local_certificate_conditions(params, formation_data)
    info: dict = {"max_speed": W, "local_conditions_unmet": reasons}
    limits = step_limits(params, formation_data)
    info.update(limits)
    if not reasons and not formation_data.get("stable", False):
        info["method"] = None
        if formation_data.get("stability") == "saddle":
            return Check("formation.closed_loop", FAIL,
                         "the formation equilibrium is a saddle of Phi, so the coupled loop (a "
                         "gradient flow of Phi once headings align) leaves it"), info
        return Check("formation.closed_loop", INCONCLUSIVE,
                     "no local certificate: the formation equilibrium is not a resolved strict "
                     "local minimum of Phi (" + str(formation_data.get("stability_evidence"))
                     + "); a degenerate minimum may still be stable, but not asymptotically "
                       "by this argument"), info
    if not reasons:
        from ..tracking import checks as tracking_checks

        spec = formation_data.get("spectrum") or {}
        bound = tracking_checks.certified_bound(params.tracking, W)
        if bound.status != PASS:
            info["method"] = None
            return Check("formation.closed_loop", INCONCLUSIVE,
                         f"the local certificate needs the single-robot tracking bound, which "
                         f"is not proved: {bound.message}"), info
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
            f"definite modulo the rotation about P_r{rate_txt}); local, not global"), info
    # Local certificate unavailable: fall back to the small-gain condition.
    from ..tracking import checks as tracking_checks
    from ..tracking import coupled

    cert = tracking_checks.certified_bound(params.tracking, W)
    kappa = None
    if cert.status == PASS and W > 0:
        kappa = cert.d / W
    if kappa is not None and not (math.isfinite(params.tracking.v_max)
                                  or math.isfinite(params.tracking.w_max)
                                  or params.tracking.sample_period > 0 or params.obstacles):
        sg = coupled.small_gain(params, kappa)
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


def check_section(params) -> CheckSection:
    """The formation section with the ``formation.closed_loop`` check added."""
    from ..formation import formation_section

    section = formation_section(params)
    check, info = assess_closed_loop(params, section.data)
    section.data["closed_loop"] = info
    section.checks.append(check)
    return section
