"""The ``tracking`` section of ``cno-analysis check`` (CONTRACT.md s. 2): the ultimate bounds
of (eq. 5), the method that certified them, and the simulated worst case beside them.

``d`` and ``delta`` are reported only from a validated certificate (the SOS certificate of
:mod:`cno_analysis.certify.sos`); when none is available they are ``None`` and the check is
``inconclusive``. The extras give each method's numbers: the closed forms
(:mod:`~cno_analysis.tracking.bounds`), the linearisation (:mod:`~cno_analysis.tracking.linear`),
the LMI (:mod:`cno_analysis.certify.lmi`), the simulated worst case
(:mod:`~cno_analysis.tracking.adversary`), the formation small-gain condition and the Fig. 4
horizon bound (:mod:`~cno_analysis.tracking.coupled`).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..certify import lmi as lmi_mod
from ..certify import sos as sos_mod
from ..certify import store
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection
from . import adversary, bounds, coupled, linear
from .error_dynamics import feedforward_flag, polar_polynomial_data, polar_rates

__all__ = ["SOUNDNESS_RTOL", "TrackingAnalysis", "analyse_tracking", "certified_bound",
           "lmi_bounds", "check_section"]

#: A simulated lim sup may exceed the certified d by this relative amount before it counts as
#: a contradiction: the integrator tolerance (1e-8) and the tail estimate of the lim sup.
SOUNDNESS_RTOL = 1e-6
#: Exact feed-forward: the certificate must be within 10 % of W / gamma (issue 5).
FF_TIGHTNESS = 0.10
#: ... of (W + W_FLOOR) / gamma: the SOS margins scale with max(W, 1e-6), so at W = 0 the
#: certified d is a few 1e-7 / gamma, not 0 (measured 3.7e-7 for gamma = 5).
W_FLOOR = 1e-5


@functools.lru_cache(maxsize=32)
def certified_bound(tracking, W: float) -> sos_mod.UltimateBoundCertificate:
    """The validated SOS certificate of lim sup rho <= d for |dP_d/dt| <= W (both variants).

    Cached per (tracking section, W); treat the result as read-only (copy before editing).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> cert = certified_bound(DEFAULT.tracking, 1.0)
    >>> cert.status, cert.d < 1.1 * 1.0 / DEFAULT.tracking.gamma
    ('pass', True)
    """
    ff = feedforward_flag(tracking)
    name = store.key("sos", tracking.k, tracking.gamma, ff, W)
    proposal = store.load(name)
    if proposal is not None:
        # A stored proposal is only a candidate: the same solver-free validation decides.
        cert = sos_mod.revalidate(proposal, k=tracking.k, gamma=tracking.gamma)
        if cert.status == PASS:
            cert.timings["from_store"] = True
            return cert
    data = polar_polynomial_data(tracking.k, tracking.gamma, ff)
    cert = sos_mod.certify_ultimate_bound(data.F, data.G, W, tracking.k, tracking.gamma,
                                          feedforward=ff)
    if cert.status == PASS:
        store.save(name, cert)
    return cert


def _ellipsoid(A, B, c):
    """:func:`lmi.smallest_invariant_ellipsoid`, reusing a stored (P, alpha) after re-validation."""
    name = store.key("lmi", A, B, c)
    proposal = store.load(name)
    if proposal is not None:
        P, alpha = proposal
        result = lmi_mod.revalidate_ellipsoid(A, B, c, P, alpha)
        if result.status == PASS:
            return result
    result = lmi_mod.smallest_invariant_ellipsoid(A, B, c)
    if result.status == PASS:
        store.save(name, (result.P, result.alpha))
    return result


def lmi_bounds(tracking, W: float) -> dict:
    """Invariant-ellipsoid bounds of the linearised error system (local, not certificates of
    the nonlinear loop).

    Exact feed-forward: the polar dynamics linearised at (rho, dphi) = (0, 0) with input u_par,
    |u_par| <= W (CasADi Jacobians at rho = 1, where rho' is already linear in rho).
    No feed-forward: the line-trailing motion at speed W/2 (:func:`linear.linearise`) with
    target-velocity perturbations |du| <= W/2, so |u| <= W; d = rho* + extent.
    """
    ff = feedforward_flag(tracking)
    if ff:
        h = 1e-6
        r0, p0 = polar_rates(1.0, 0.0, 0.0, 0.0, tracking.k, tracking.gamma, ff)
        r1, p1 = polar_rates(1.0 + h, 0.0, 0.0, 0.0, tracking.k, tracking.gamma, ff)
        r2, p2 = polar_rates(1.0, h, 0.0, 0.0, tracking.k, tracking.gamma, ff)
        ra, pa = polar_rates(1.0, 0.0, h, 0.0, tracking.k, tracking.gamma, ff)
        A = np.array([[r1 - r0, r2 - r0], [p1 - p0, p2 - p0]]) / h
        Bm = np.array([[ra - r0], [pa - p0]]) / h * W
        Cr, Cd = np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])
        base_r, base_d = 0.0, 0.0
        where = "polar linearisation at rho = 0, dphi = 0, |u_par| <= W"
    else:
        lin = linear.linearise(tracking, W / 2)
        A, Bm, Cr, Cd = lin.A, lin.B_u * (W / 2), lin.C_rho, lin.C_dphi
        base_r, base_d = lin.rho_star, abs(lin.dphi_star)
        where = "line-trailing motion at speed W/2, |du| <= W/2"
    er = _ellipsoid(A, Bm, Cr)
    ed = _ellipsoid(A, Bm, Cd)
    ok = er.status == PASS and ed.status == PASS
    return {"status": PASS if ok else INCONCLUSIVE, "where": where,
            "d": base_r + er.extent if ok else None,
            "delta": base_d + ed.extent if ok else None,
            "alpha": [er.alpha, ed.alpha], "message": f"{er.message}; {ed.message}",
            "A_eigenvalues": [[float(e.real), float(e.imag)] for e in np.linalg.eigvals(A)]}


@dataclass
class TrackingAnalysis:
    """Everything the tracking section reports."""

    d: float | None
    delta: float | None
    method: str
    certificate: object
    analytic: dict
    linearisation: dict
    lmi: dict
    worst: object
    small_gain: object
    horizon: dict
    applicable: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        cert = self.certificate
        sim = self.worst.limsup_rho if self.worst is not None else None
        return {
            "d": self.d, "delta": self.delta, "method": self.method,
            "feedforward": self.analytic["feedforward"],
            "W": self.analytic["W"],
            "sos": cert.to_dict() if cert is not None else None,
            "analytic": self.analytic,
            "linearisation": self.linearisation,
            "lmi": self.lmi,
            "simulated_worst": self.worst.to_dict() if self.worst is not None else None,
            "ratio_certified_to_simulated": (self.d / sim if self.d and sim else None),
            "formation_small_gain": self.small_gain.to_dict() if self.small_gain else None,
            "fig4_horizon": self.horizon,
            "not_applicable": self.applicable,
            "timings_s": self.timings,
        }


def analyse_tracking(params, *, simulate: bool = True) -> TrackingAnalysis:
    """Run every tracking analysis on ``params`` (see module docstring)."""
    tr = params.tracking
    W = params.reference.max_speed
    ff = bool(feedforward_flag(tr))
    timings = {}
    notes = []
    if math.isfinite(tr.v_max) or math.isfinite(tr.w_max):
        notes.append("v_max / w_max saturate the law: the certificate is for the unsaturated "
                     "law (eq. 4)")
    if tr.sample_period > 0:
        notes.append("sample_period > 0: the certificate is for continuous control; see the "
                     "sampled-data linearisation")
    t0 = time.perf_counter()
    cert = certified_bound(tr, W)
    timings["sos"] = time.perf_counter() - t0
    d = cert.d if cert.status == PASS and not notes else None
    delta = cert.delta if cert.status == PASS and not notes else None
    d_ff, delta_ff = bounds.exact_feedforward_bound(W, tr.gamma)
    worst_circle = bounds.worst_circle(W, tr.k, tr.gamma, ff)
    analytic = {"feedforward": tr.feedforward, "W": W,
                "exact_feedforward_d": d_ff, "exact_feedforward_delta": delta_ff,
                "line_steady_rho": bounds.line_steady_error(W, tr.gamma),
                "worst_circle_rho": worst_circle[0], "worst_circle_omega": worst_circle[1],
                "circle_steady_state_exists_below_omega": None if ff else tr.k * math.pi}
    t0 = time.perf_counter()
    lin_info: dict = {}
    try:
        lin_line = linear.linearise(tr, W)
        lin_info["line"] = lin_line.to_dict()
        lin_info["max_stable_sample_period"] = linear.max_stable_sample_period(lin_line)
        if tr.sample_period > 0:
            rad = float(np.max(np.abs(np.linalg.eigvals(
                linear.sampled_closed_loop(lin_line, tr.sample_period)))))
            lin_info["sampled_spectral_radius"] = rad
        om = worst_circle[1] if worst_circle[1] > 0 else 1.0
        lin_info["circle"] = linear.linearise(tr, W, om).to_dict()
    except ValueError as exc:
        lin_info["error"] = str(exc)
    timings["linear"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        lmi = lmi_bounds(tr, W)
    except ValueError as exc:
        lmi = {"status": INCONCLUSIVE, "message": str(exc), "d": None, "delta": None}
    timings["lmi"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    worst = adversary.worst_case_search(tr, W) if simulate else None
    timings["simulation"] = time.perf_counter() - t0
    kappa = (cert.d / W) if (cert.status == PASS and W > 0) else (1 / tr.gamma if ff else None)
    sg = coupled.small_gain(params, kappa) if kappa is not None else None
    T = 10.0
    horizon = {"T": T, "W_T": coupled.chirp_speed_bound(T),
               "d_T": coupled.horizon_bound(T, tr.gamma) if ff else None,
               "note": "single robot / leader with exact feed-forward" if ff else
                       "no horizon bound without feed-forward is computed"}
    method = ("sos: V = rho p(dphi), S-procedure over |u| <= W, "
              + ("cascade on the invariant |dphi| <= 0.1" if ff else "p of degree 4")
              + "; validated without the solver")
    return TrackingAnalysis(d, delta, method, cert, analytic, lin_info, lmi, worst, sg, horizon,
                            notes, timings)


def check_section(params) -> CheckSection:
    """The ``tracking`` section and its checks (CONTRACT.md s. 2)."""
    a = analyse_tracking(params)
    cert = a.certificate
    W = params.reference.max_speed
    checks = []
    if a.applicable:
        checks.append(Check("tracking.certificate", INCONCLUSIVE,
                            "no certified bound for this parameter set: " + "; ".join(a.applicable)))
    elif cert.status == PASS:
        checks.append(Check("tracking.certificate", PASS,
                            f"lim sup rho <= d = {a.d:.6g}, lim sup |dphi| <= {a.delta:.6g} for "
                            f"every target with |u| <= {W:g}: {cert.message}"))
    else:
        checks.append(Check("tracking.certificate", INCONCLUSIVE, cert.message))
    if a.d is not None and params.tracking.feedforward == "exact":
        ref = a.analytic["exact_feedforward_d"]
        upper = (W + W_FLOOR) / params.tracking.gamma * (1 + FF_TIGHTNESS)
        ok = ref * (1 - SOUNDNESS_RTOL) <= a.d <= upper
        checks.append(Check("tracking.analytic", PASS if ok else FAIL,
                            f"certified d = {a.d:.6g} vs W/gamma = {ref:.6g} "
                            f"(must lie in [W/gamma, {1 + FF_TIGHTNESS:g} (W + {W_FLOOR:g})/gamma]"
                            f" = [{ref:.6g}, {upper:.6g}])"))
    if a.worst is not None and a.d is not None:
        sim = a.worst.limsup_rho
        ok = sim <= a.d * (1 + SOUNDNESS_RTOL)
        checks.append(Check("tracking.simulation", PASS if ok else FAIL,
                            f"worst simulated lim sup rho = {sim:.6g} ({a.worst.where}) "
                            f"{'<=' if ok else '>'} certified d = {a.d:.6g}; ratio "
                            f"{a.d / sim:.3g}" if sim > 0 else f"simulated 0, d = {a.d:.6g}"))
    # The coupled formation loop is judged by ``formation.closed_loop`` (cno_analysis/
    # closed_loop.py), which tries a local certificate first and this small-gain condition
    # second; the small-gain numbers stay in this section's data.
    if params.tracking.sample_period > 0 and "sampled_spectral_radius" in a.linearisation:
        rad = a.linearisation["sampled_spectral_radius"]
        checks.append(Check("tracking.sampled_linear", PASS if rad < 1 else FAIL,
                            f"ZOH linearisation at h = {params.tracking.sample_period:g}: "
                            f"spectral radius {rad:.4g} (largest stable h "
                            f"{a.linearisation.get('max_stable_sample_period')})"))
    return CheckSection("tracking", a.to_dict(), checks)
