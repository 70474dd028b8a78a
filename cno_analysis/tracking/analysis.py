"""Every tracking analysis of one parameter set: the ultimate bounds of (eq. 5), the method that
certified them, and the simulated worst case beside them (the ``tracking`` section of ``check``
judges them: :mod:`cno_analysis.check.tracking_section`).

``d`` and ``delta`` are reported only from a validated certificate (the SOS certificate of
:mod:`cno_analysis.certify.sos`); when none is available they are ``None``. The extras give each
method's numbers: the closed forms (:mod:`~cno_analysis.tracking.bounds`), the linearisation
(:mod:`~cno_analysis.tracking.linear`), the LMI (:mod:`cno_analysis.certify.lmi`), the simulated
worst case (:mod:`~cno_analysis.tracking.adversary`), the formation small-gain condition and the
Fig. 4 horizon bound (:mod:`~cno_analysis.tracking.coupled`).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..certify import lmi as lmi_mod
from ..certify import store
from ..certify.problem import TrackingProblem, tracking_problem
from ..certify.verify import (EnvelopeCertificate, TrackingProof, certificate_from_json, prove,
                              scale_bound)
from ..status import INCONCLUSIVE, PASS
from . import adversary, bounds, coupled, linear
from .error_dynamics import feedforward_flag, polar_rates

if TYPE_CHECKING:
    from ..params import Params, TrackingParams

__all__ = ["TrackingBound", "TrackingAnalysis", "analyse_tracking", "certified_bound",
           "lmi_bounds"]

@dataclass(frozen=True)
class TrackingBound:
    """The certified ultimate bounds of (eq. 5) for one tracking section and target speed W.

    Immutable: nothing a caller does to it can change what ``check`` reports.

    Attributes
    ----------
    status : str
        ``pass`` only when the certificate was proved in interval arithmetic for exactly this
        problem (:func:`cno_analysis.certify.verify.prove`); else ``inconclusive``.
    d, delta : float or None
        lim sup rho <= d and lim sup |dphi| <= delta for *every* target with |u| <= W,
        targets that reach and pass through the robot included. ``delta`` is pi whenever
        W > 0 (a target can always force rho = 0, after which dphi restarts at pi) or there
        is no feed-forward; 0 for exact feed-forward with W = 0.
    kind : str or None
        ``"envelope"`` (exact feed-forward, V = rho / f(dphi)) or ``"rho_p"`` (V = rho p(dphi)).
    certificate, proof
        The certificate data (unit W) and its proof.
    assuming_no_pass_through : dict or None
        Bounds that hold only if rho(t) > 0 for all t after some time (exact feed-forward:
        d = W / gamma, delta = 0, the cascade argument); never used by the verdict.
    """

    status: str
    d: float | None
    delta: float | None
    kind: str | None
    method: str
    message: str
    W: float
    certificate: object
    proof: TrackingProof | None
    assuming_no_pass_through: tuple | None
    timings: tuple

    def lyapunov(self, rho, dphi):
        """V(rho, dphi) of the certificate, scaled so that {V <= 1} is the ultimate set
        (numpy, for figures)."""
        rho, dphi = np.asarray(rho, float), np.asarray(dphi, float)
        cert = self.certificate
        if self.status != PASS or self.W <= 0:
            raise ValueError("no proved certificate with W > 0 to evaluate")
        if isinstance(cert, EnvelopeCertificate):
            psi = np.arccos(np.clip(np.abs(dphi) / math.pi, -1.0, 1.0))
            f = sum(a * np.cos(2 * n * psi) for n, a in enumerate(cert.chebyshev))
            return rho / (self.W * f)
        p = sum(c * np.sin(dphi) ** i * np.cos(dphi) ** j for (i, j), c in cert.p)
        return rho * p / (self.W * cert.beta_unit)

    def to_dict(self) -> dict:
        return {"status": self.status, "d": self.d, "delta": self.delta, "kind": self.kind,
                "method": self.method, "message": self.message, "W": self.W,
                "certificate": self.certificate.to_json() if self.certificate else None,
                "proof": self.proof.to_dict() if self.proof else None,
                "assuming_no_pass_through": (dict(self.assuming_no_pass_through)
                                             if self.assuming_no_pass_through else None),
                "timings_s": dict(self.timings)}


#: Tag of the no-feed-forward builder in the store's inputs (a new tag leaves older proposals).
NO_FEEDFORWARD_BUILDER = "cosine-lp-12, then sos-4"


def _stored_or_new(problem: TrackingProblem):
    """(certificate, proof, timings) for the unit problem: a stored proposal is only a
    candidate, proved again here; otherwise build (exact feed-forward: the envelope LP; none:
    the cosine-series LP, then the SOS program) and prove."""
    inputs = {"k": problem.k.hex(), "gamma": problem.gamma.hex(),
              "feedforward": problem.feedforward}
    if problem.feedforward == "none":
        # proposals of the SOS-only builder are not reused: the cosine LP is tighter
        inputs["builder"] = NO_FEEDFORWARD_BUILDER
    data = store.load("tracking", inputs)
    if data is not None:
        try:
            cert = certificate_from_json(data)
        except ValueError:
            cert = None
        if cert is not None:
            proof = prove(problem, cert)
            if proof.status == PASS:
                return cert, proof, {"from_store": True, "prove": proof.seconds}
    if problem.feedforward == "exact":
        from ..certify.envelope import certify_envelope

        # aim at the exact worst case (tracking.analytic asks for d within 10 % of it); when
        # its integration gives up (k / gamma ~ 1e-22), the first proved certificate
        try:
            target = bounds.passthrough_worst_case(problem.k, problem.gamma, 1.0)[0]
        except RuntimeError:
            target = None
        cert, proof, timings = certify_envelope(problem, target=target)
    else:
        from ..certify.cosine_lp import certify_cosine_lp
        from ..certify.sos import certify_ultimate_bound

        # the cosine-series LP first (tighter, and it reaches small k / gamma); the degree-4
        # SOS program when its proposal is not proved
        cert, proof, timings = certify_cosine_lp(problem)
        timings = {f"cosine_lp.{name}": v for name, v in timings.items()}
        if proof is None or proof.status != PASS:
            lp_why = (f"the cosine LP's proposal: {proof.message}" if proof is not None else
                      "no feasible cosine LP")
            try:
                res = certify_ultimate_bound(problem)
            except ValueError as exc:   # gains where the model's polynomial fit fails
                return None, None, {**timings, "message": f"no certificate could be built "
                                                          f"({lp_why}; the SOS program: {exc})"}
            cert, proof = res.certificate, res.proof
            timings.update(res.timings)
            if cert is None:
                timings["message"] = f"{lp_why}; the SOS program: {res.message}"
    if cert is not None and proof is not None and proof.status == PASS:
        store.save("tracking", inputs, cert.to_json())
    return cert, proof, timings


@functools.lru_cache(maxsize=64)
def _unit_bound(problem: TrackingProblem):
    t0 = time.perf_counter()
    cert, proof, timings = _stored_or_new(problem)
    timings = dict(timings)
    timings["total"] = time.perf_counter() - t0
    why = timings.get("message")   # why no certificate was built (the timings are numbers)
    return cert, proof, tuple(sorted((k, v) for k, v in timings.items()
                                     if isinstance(v, (int, float, bool)))), why


def certified_bound(tracking: TrackingParams, W: float) -> TrackingBound:
    """The proved ultimate bounds (d, delta) of (eq. 5) for every target with |dP_d/dt| <= W.

    Parameters
    ----------
    tracking : TrackingParams
        The ``[tracking]`` section (``params.tracking``), not a whole ``Params``.
    W : float
        ``reference.max_speed``, >= 0.

    Returns
    -------
    TrackingBound
        Frozen; ``status`` is ``pass`` only for a certificate proved for exactly this problem.

    Raises
    ------
    ParameterError
        For a wrong section type or a bad W, naming the field (``tracking``,
        ``reference.max_speed``).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> b = certified_bound(DEFAULT.tracking, 1.0)
    >>> b.status, b.kind, 0.2535 <= b.d <= 0.28, b.delta == math.pi
    ('pass', 'envelope', True, True)
    >>> round(b.d, 4)
    0.2612
    >>> certified_bound(DEFAULT, 1.0)                     # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    cno_analysis.errors.ParameterError: tracking: must be the [tracking] section ...
    """
    problem = tracking_problem(tracking, W)
    unit = problem.unit()
    cert, proof, timings, unbuilt = _unit_bound(unit)
    ff = problem.feedforward == "exact"
    no_pass = ((("d", problem.W / problem.gamma), ("delta", 0.0),
                ("assumption", "rho(t) > 0 for every t after some time (no target passes "
                               "through the robot): then dphi = dphi(t0) e^{-k t} -> 0")) if ff
               else None)
    if proof is None or proof.status != PASS:
        why = proof.message if proof is not None else (unbuilt or
                                                       "no certificate could be built")
        return TrackingBound(INCONCLUSIVE, None, None, getattr(cert, "kind", None),
                             _method(problem), f"no proved bound: {why}", problem.W, cert,
                             proof, no_pass, timings)
    d = prove_scaled(problem, proof)
    delta = (0.0 if problem.W == 0 else math.pi) if ff else math.pi
    # the proof is of the unit problem (W = 1); the bound scales with W
    scaled = (f"; scaled to |u| <= W = {problem.W:g}: d = W x {proof.d_unit:.6g} = {d:.6g}"
              if problem.W != unit.W else "")
    return TrackingBound(PASS, d, delta, cert.kind, _method(problem),
                         f"{proof.message} (for |u| <= {unit.W:g}){scaled}; delta = {delta:.6g}"
                         + (" (a target can force rho = 0, after which dphi restarts at pi)"
                            if ff and problem.W > 0 else ""),
                         problem.W, cert, proof, no_pass, timings)


def prove_scaled(problem: TrackingProblem, unit_proof: TrackingProof) -> float:
    """d = W d_unit rounded up (0 for W = 0: the unit bound holds for every W' > 0 >= W)."""
    return scale_bound(problem.W, unit_proof.d_unit)


def _method(problem: TrackingProblem) -> str:
    if problem.feedforward == "exact":
        return ("envelope: V = rho / (W f(dphi)), f an even Chebyshev series from a grid LP, "
                "over the whole heading range (targets passing through the robot included); "
                "proved in interval arithmetic")
    return ("rho p: V = rho p(dphi), p a cosine series from a grid LP (else of degree 4 from "
            "an SOS program), over |u| <= W on the whole heading range; proved in interval "
            "arithmetic")


def _ellipsoid(A, B, c):
    """:func:`lmi.smallest_invariant_ellipsoid`, reusing a stored (P, alpha) after re-validation."""
    inputs = {"A": np.asarray(A, float).tolist(), "B": np.asarray(B, float).tolist(),
              "c": np.asarray(c, float).tolist()}
    data = store.load("lmi", inputs)
    if data is not None:
        try:
            P, alpha = np.array(data["P"], dtype=float), float(data["alpha"])
            result = lmi_mod.revalidate_ellipsoid(A, B, c, P, alpha)
            if result.status == PASS:
                return result
        except (KeyError, TypeError, ValueError):
            pass
    result = lmi_mod.smallest_invariant_ellipsoid(A, B, c)
    if result.status == PASS:
        store.save("lmi", inputs, {"P": np.asarray(result.P).tolist(), "alpha": result.alpha})
    return result


def lmi_bounds(tracking, W: float) -> dict:
    """Invariant-ellipsoid bounds of the linearised error system (local, not certificates of
    the nonlinear loop).

    Exact feed-forward: the polar dynamics linearised at (rho, dphi) = (0, 0) with input u_par,
    |u_par| <= W (CasADi Jacobians at rho = 1, where rho' is already linear in rho).
    No feed-forward: the line-trailing motion at speed W/2 (:func:`linear.linearise`) with
    target-velocity perturbations |du| <= W/2, so |u| <= W; d = rho* + extent.

    Raises
    ------
    ParameterError
        For a ``tracking`` that is not a ``TrackingParams`` or a bad W (as
        :func:`certified_bound`).
    """
    tracking_problem(tracking, W)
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


#: The label of ``assuming_unsaturated_continuous`` (the reasons follow it).
UNSATURATED_CONTINUOUS_ASSUMPTION = ("proved for the unsaturated law (eq. 4) under continuous "
                                     "control, which this parameter set does not have: ")


@dataclass(frozen=True)
class TrackingAnalysis:
    """Everything the tracking section reports (frozen: the gate reads it, never changes it)."""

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
    simulation_skipped: str | None = None

    def to_dict(self) -> dict:
        cert = self.certificate
        sim = self.worst.limsup_rho if self.worst is not None else None
        cert_dict = cert.to_dict() if cert is not None else None
        unsaturated = None
        if self.applicable and cert_dict is not None:
            # the proof is of the unsaturated, continuous law (eq. 4), not of this loop: it is
            # kept under a labelled key, and ``certificate`` says nothing is certified
            reasons = "; ".join(self.applicable)
            unsaturated = {"assumption": UNSATURATED_CONTINUOUS_ASSUMPTION + reasons,
                           **cert_dict}
            cert_dict = {"status": INCONCLUSIVE, "d": None, "delta": None, "kind": cert.kind,
                         "method": cert.method, "W": self.analytic["W"],
                         "message": f"no certificate for this loop: {reasons} (the proof for "
                                    f"the unsaturated, continuous law is under "
                                    f"assuming_unsaturated_continuous)"}
        return {
            "d": self.d, "delta": self.delta, "method": self.method,
            "feedforward": self.analytic["feedforward"],
            "W": self.analytic["W"],
            "certificate": cert_dict,
            "sos": cert_dict if cert is not None and cert.kind == "rho_p" else None,
            "assuming_no_pass_through": (dict(cert.assuming_no_pass_through)
                                         if cert is not None and cert.assuming_no_pass_through
                                         and not self.applicable else None),
            "assuming_unsaturated_continuous": unsaturated,
            "analytic": self.analytic,
            "linearisation": self.linearisation,
            "lmi": self.lmi,
            "simulated_worst": self.worst.to_dict() if self.worst is not None else None,
            "simulation_skipped": self.simulation_skipped,
            "ratio_certified_to_simulated": (self.d / sim if self.d and sim else None),
            "formation_small_gain": self.small_gain.to_dict() if self.small_gain else None,
            "fig4_horizon": self.horizon,
            "not_applicable": self.applicable,
            "timings_s": self.timings,
        }


#: The last results of :func:`_closed_forms`, keyed by the exact bits of (tracking, W).
_CLOSED_FORMS: collections.OrderedDict = collections.OrderedDict()
_CLOSED_FORMS_SIZE = 256
_CLOSED_FORMS_LOCK = threading.Lock()


def _closed_forms(tr, W: float, ff: bool):
    """(analytic, linearisation, lmi, seconds of the linearisation, of the LMI): the parts of
    the analysis that depend on the ``[tracking]`` section and W only (a sweep over the
    potential meets the same ones at every point). Deterministic, so the last results are
    kept per process and returned as deep copies; the seconds are those of the first run."""
    key = (tuple(repr(getattr(tr, f.name)) for f in dataclasses.fields(tr)), repr(W), ff)
    with _CLOSED_FORMS_LOCK:
        hit = _CLOSED_FORMS.get(key)
    if hit is None:
        hit = _compute_closed_forms(tr, W, ff)
        with _CLOSED_FORMS_LOCK:
            _CLOSED_FORMS[key] = hit
            while len(_CLOSED_FORMS) > _CLOSED_FORMS_SIZE:
                _CLOSED_FORMS.popitem(last=False)
    return _copy_plain(hit)


def _copy_plain(x):
    """Deep copy of plain data (dict, list, tuple, ndarray, scalars), ~10x copy.deepcopy."""
    if isinstance(x, dict):
        return {k: _copy_plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_copy_plain(v) for v in x)
    if isinstance(x, np.ndarray):
        return x.copy()
    return x


def _compute_closed_forms(tr, W: float, ff: bool):
    d_ff, delta_ff = bounds.exact_feedforward_bound(W, tr.gamma)
    worst_circle = bounds.worst_circle(W, tr.k, tr.gamma, ff)
    analytic = {"feedforward": tr.feedforward, "W": W,
                "exact_feedforward_d": d_ff, "exact_feedforward_delta": delta_ff,
                "exact_feedforward_assumption": "no target passes through the robot",
                "passthrough_worst_d": (bounds.passthrough_worst_case(tr.k, tr.gamma, W)[0]
                                        if ff else None),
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
    t_lin = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        lmi = lmi_bounds(tr, W)
    except ValueError as exc:
        lmi = {"status": INCONCLUSIVE, "message": str(exc), "d": None, "delta": None}
    t_lmi = time.perf_counter() - t0
    return analytic, lin_info, lmi, t_lin, t_lmi


def analyse_tracking(params: Params, *, simulate: bool = True) -> TrackingAnalysis:
    """Every tracking analysis of ``params``: certificate, closed forms, linearisation, LMI,
    adversarial simulation, the formation small-gain condition and the Fig. 4 horizon.

    Parameters
    ----------
    params : Params
        A whole parameter set.
    simulate : bool
        Run the adversarial simulations (the worst simulated lim sup rho).

    Returns
    -------
    TrackingAnalysis
        ``d``, ``delta`` (eq. 5; ``None`` when not certified for this set), ``certificate``
        (:func:`certified_bound`), ``analytic``, ``linearisation``, ``lmi``, ``worst``, ...

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> a = analyse_tracking(DEFAULT, simulate=False)
    >>> round(a.d, 4), round(a.analytic["exact_feedforward_d"], 4)   # d >= W/gamma = 0.2
    (0.2612, 0.2)
    """
    from ..params import require_params

    params = require_params(params)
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
    timings["certificate"] = time.perf_counter() - t0
    d = cert.d if cert.status == PASS and not notes else None
    delta = cert.delta if cert.status == PASS and not notes else None
    analytic, lin_info, lmi, t_lin, t_lmi = _closed_forms(tr, W, ff)
    timings["linear"] = t_lin
    timings["lmi"] = t_lmi
    t0 = time.perf_counter()
    skip = adversary.simulation_out_of_budget(tr) if simulate else None
    if skip:
        notes_sim = skip
        worst = None
    else:
        notes_sim = None
        try:
            worst = adversary.worst_case_search(tr, W) if simulate else None
        except RuntimeError as exc:  # CVODES gave up (too much work, error test failures)
            worst = None
            first = str(exc).strip().splitlines()
            notes_sim = ("a simulated witness did not finish (the integrator: "
                         f"{first[-1].strip() if first else type(exc).__name__})")
    timings["simulation"] = time.perf_counter() - t0
    # the small-gain condition needs this loop's own gain: none under saturation or sampling
    kappa = (cert.d / W) if (cert.status == PASS and W > 0 and not notes) else None
    sg = coupled.small_gain(params, kappa) if kappa is not None else None
    T = 10.0
    horizon = {"T": T, "W_T": coupled.chirp_speed_bound(T),
               "d_T": coupled.horizon_bound(T, tr.gamma) if ff else None,
               "note": "single robot / leader with exact feed-forward" if ff else
                       "no horizon bound without feed-forward is computed"}
    return TrackingAnalysis(d, delta, cert.method, cert, analytic, lin_info, lmi, worst, sg, horizon,
                            notes, timings, notes_sim)
