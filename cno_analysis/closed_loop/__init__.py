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

Neither applying is ``inconclusive``, never ``pass``. This module computes the conditions and
numbers; the ``formation.closed_loop`` check judges them
(:func:`cno_analysis.check.formation_section.assess_closed_loop`).
"""

from __future__ import annotations

import math

from ..status import PASS

__all__ = ["RK4_REAL_STABILITY", "step_limits", "rk4_limit", "local_certificate_conditions",
           "small_gain_fallback"]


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


def small_gain_fallback(params):
    """(single-robot bound, small-gain result or None) of the fallback certificate: the small
    gain of :mod:`cno_analysis.tracking.coupled` with kappa = d / W, evaluated only for a proved
    bound, W > 0 and a continuous unsaturated law without obstacles (else ``None``)."""
    from ..tracking import coupled
    from ..tracking.analysis import certified_bound

    W = params.reference.max_speed
    cert = certified_bound(params.tracking, W)
    kappa = None
    if cert.status == PASS and W > 0:
        kappa = cert.d / W
    if kappa is not None and not (math.isfinite(params.tracking.v_max)
                                  or math.isfinite(params.tracking.w_max)
                                  or params.tracking.sample_period > 0 or params.obstacles):
        return cert, coupled.small_gain(params, kappa)
    return cert, None
