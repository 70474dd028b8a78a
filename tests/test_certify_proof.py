"""Tracking certificates that hold for every target (issue 10): the interval-arithmetic proof
(certify/interval.py, certify/verify.py), the envelope certificate for exact feed-forward
(certify/envelope.py), and every way of forging or misusing a certificate.

Independent references: the exact pass-through worst case (an ODE integration of the reduced
model, tracking/bounds.passthrough_worst_case, no Lyapunov function) and the
pursuit-and-pass-through adversary simulated on the full unicycle (CasADi closed loop,
tracking/adversary.passthrough_run).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cno_analysis.certify import lmi, validate
from cno_analysis.certify.envelope import build_envelope, certify_envelope
from cno_analysis.certify.interval import prove_positive
from cno_analysis.certify.problem import TrackingProblem, tracking_problem
from cno_analysis.certify.verify import (EnvelopeCertificate, certificate_from_json, prove)
from cno_analysis.errors import ParameterError
from cno_analysis.params import DEFAULT
from cno_analysis.status import INCONCLUSIVE, PASS
from cno_analysis.check import tracking_section
from cno_analysis.tracking import adversary, analysis, bounds

#: The simulated pass-through restarts dphi at pi - PASS_SWITCH_DPHI (1e-4) and integrates at
#: rtol 1e-9: its peak lies within 1e-4 relative of the ODE envelope, below it.
PASSTHROUGH_RTOL = 1e-4
#: The envelope LP demands E1 >= 1 + 5e-3 on a grid and a degree-32 series: measured 1-3 %
#: above the exact worst case over k / gamma in [0.05, 20]; 10 % is issue 10's tightness goal.
ENVELOPE_RTOL = 0.10


def unit(k, g, ff="exact"):
    return TrackingProblem(float(k), float(g), ff, 1.0)


@pytest.fixture(scope="module")
def default_envelope():
    cert, proof, _ = certify_envelope(unit(5.0, 5.0))
    assert proof.status == PASS, proof.message
    return cert


# ----------------------------------------------------------------------------- interval prover

def test_interval_prover_on_known_functions():
    assert prove_positive(lambda x: x.cos() + 1.0 + 1e-6, -math.pi, math.pi).holds
    r = prove_positive(lambda x: x * x - 2 * x + 1.0001, -3.0, 3.0)   # min 1e-4 at x = 1
    assert r.holds and 0 < r.lower <= 1e-4
    assert not prove_positive(lambda x: x * x - 2 * x + 1.0, -3.0, 3.0).holds   # 0 at x = 1
    bad = prove_positive(lambda x: x.sin(), 0.1, 4.0)                 # sin < 0 beyond pi
    assert not bad.holds and bad.worst[0] > math.pi


def test_interval_prover_covers_the_irrational_end():
    # cos(pi/2) = 0 lies just beyond the float pi/2: covering [0, nextafter(pi/2)] must fail
    assert prove_positive(lambda x: x.cos(), 0.0, math.pi / 2 - 1e-9).holds
    assert not prove_positive(lambda x: x.cos(), 0.0, math.nextafter(math.pi / 2, 2)).holds


# ----------------------------------------------------------------------------- the pass-through

def test_passthrough_worst_case_of_the_issue():
    # issue 10: k = gamma = 5, W = 1: a target passing through every cycle reaches 0.2535
    worst, th, rho = bounds.passthrough_worst_case(5.0, 5.0, 1.0)
    assert worst == pytest.approx(0.2535, abs=5e-5)
    # the turn ends at W / gamma (the line), from below or above
    assert rho[-1] == pytest.approx(0.2, rel=1e-2)


@pytest.mark.parametrize("k", [1.0, 5.0, 8.0])   # k / gamma < 2: the turn peaks inside
def test_full_unicycle_passthrough_matches_the_reduced_model(k):
    tr = dataclasses.replace(DEFAULT.tracking, k=k, feedforward="exact")
    sim = adversary.passthrough_run(tr, 1.0, cycles=2)
    # the simulated flee ends at |dphi| = PASS_SWITCH_DPHI: compare with the ODE up to there
    _, th, rho = bounds.passthrough_worst_case(k, 5.0, 1.0)
    turn_peak = float(np.max(rho[th >= adversary.PASS_SWITCH_DPHI]))
    assert sim["limsup_rho"] == pytest.approx(turn_peak, rel=PASSTHROUGH_RTOL)
    assert sim["limsup_dphi"] > math.pi - 1e-3      # dphi restarts at pi after every pass


def test_default_certificate_covers_the_passthrough(default_envelope):
    b = analysis.certified_bound(DEFAULT.tracking, 1.0)
    assert b.status == PASS and b.kind == "envelope"
    worst = bounds.passthrough_worst_case(5.0, 5.0, 1.0)[0]
    sim = adversary.passthrough_run(DEFAULT.tracking, 1.0, cycles=2)["limsup_rho"]
    assert b.d >= max(worst, sim)
    assert b.d <= worst * (1 + ENVELOPE_RTOL)
    assert b.delta == math.pi                        # the reset after a pass
    assert b.assuming_no_pass_through is not None
    assert dict(b.assuming_no_pass_through)["d"] == pytest.approx(0.2)


def test_h_stable_set_of_the_issue_reports_the_passthrough_bound():
    from cno_analysis.params import load

    p = load("reports/sources/h_stable.toml")
    sec = tracking_section.check_section(p)
    assert sec.data["d"] >= 0.2535 and sec.data["delta"] == math.pi
    assert {c.name: c.status for c in sec.checks}["tracking.simulation"] == PASS


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ratio=st.floats(0.05, 20.0), gamma=st.floats(0.2, 50.0))
def test_envelope_never_below_the_exact_worst_case(ratio, gamma):
    k = ratio * gamma
    cert, proof, _ = certify_envelope(unit(k, gamma))
    assert proof is not None and proof.status == PASS, proof.message if proof else None
    worst = bounds.passthrough_worst_case(k, gamma, 1.0)[0]
    assert proof.d >= worst
    assert proof.d <= worst * (1 + ENVELOPE_RTOL)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(log_ratio=st.floats(-3.2, -2.0), gamma=st.floats(0.01, 400.0))
def test_slow_heading_loops_get_a_certificate_within_the_tightness_check(log_ratio, gamma):
    """k / gamma from 6e-4 to 1e-2 (an independent audit found sound certificates 13-22 %
    above the exact worst case there, failing tracking.analytic's 10 %): aimed at the exact
    worst case, the search proves one within it, and never below it."""
    k = 10.0 ** log_ratio * gamma
    worst = bounds.passthrough_worst_case(k, gamma, 1.0)[0]
    cert, proof, _ = certify_envelope(unit(k, gamma), target=worst)
    assert proof is not None and proof.status == PASS, proof.message if proof else None
    assert worst <= proof.d <= worst * (1 + tracking_section.ENVELOPE_TIGHTNESS)


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ratio=st.floats(0.05, 20.0))
def test_certified_d_never_below_the_adversary(ratio):
    # both variants: the certified d (when proved) is >= every simulated strategy's lim sup
    for ff in ("exact", "none"):
        tr = dataclasses.replace(DEFAULT.tracking, k=5.0 * ratio, gamma=5.0, feedforward=ff)
        b = analysis.certified_bound(tr, 1.0)
        if b.status != PASS:
            assert ff == "none" and b.d is None
            continue
        worst = adversary.worst_case_search(tr, 1.0, n_circles=3)
        assert b.d >= worst.limsup_rho * (1 - tracking_section.SOUNDNESS_RTOL)


# ----------------------------------------------------------------------------- tampering

def test_certificate_for_another_problem_is_refused(default_envelope):
    assert prove(unit(5.0, 2.0), default_envelope).status == INCONCLUSIVE
    assert "gamma" in prove(unit(5.0, 2.0), default_envelope).message
    forged = dataclasses.replace(default_envelope, gamma=2.0)     # relabelled, same numbers
    assert prove(unit(5.0, 2.0), forged).status == INCONCLUSIVE


def test_envelope_for_the_wrong_variant_is_refused(default_envelope):
    forged = dataclasses.replace(default_envelope, feedforward="none")
    r = prove(unit(5.0, 5.0, "none"), forged)
    assert r.status == INCONCLUSIVE and "exact feed-forward" in r.message


def test_lowered_bound_is_refused(default_envelope):
    worst = bounds.passthrough_worst_case(5.0, 5.0, 1.0)[0]
    forged = dataclasses.replace(default_envelope, d_unit=0.999 * worst)
    assert prove(unit(5.0, 5.0), forged).status == INCONCLUSIVE
    forged = dataclasses.replace(default_envelope, d_unit=0.2)   # W/gamma, the old claim
    assert prove(unit(5.0, 5.0), forged).status == INCONCLUSIVE


def test_perturbed_coefficients_are_refused(default_envelope):
    a = list(default_envelope.chebyshev)
    a[3] += 1e-3
    assert prove(unit(5.0, 5.0), dataclasses.replace(default_envelope,
                                                     chebyshev=tuple(a))).status == INCONCLUSIVE


def test_certificate_data_is_checked_on_reading(default_envelope):
    data = default_envelope.to_json()
    assert certificate_from_json(data) == default_envelope
    for bad in ({**data, "kind": "pickle"}, {**data, "chebyshev": "1,2"},
                {**data, "d_unit": float("nan")}, {**data, "feedforward": "maybe"}, [1, 2]):
        with pytest.raises(ValueError):
            certificate_from_json(bad)


def test_lmi_recheck_demands_strict_negativity():
    # x' = -x + w: M = [[-2 P + alpha P, 1], [1, -alpha]] with alpha = 1, P = 1 is singular
    # (eigenvalue 0): the boundary case must be refused; so must +1e-9
    A, B = np.array([[-1.0]]), np.array([[1.0]])
    assert validate.validate_invariant_ellipsoid(A, B, [[1.0]], 1.0, 1.0).status == INCONCLUSIVE
    # P = 1 + eps, alpha = 1: largest eigenvalue of [[-(1+eps), 1], [1, -1]] is +eps/2-ish
    eps = 2e-9
    Pm = np.array([[1.0 - eps]])
    M = np.array([[-(1 - eps), 1.0], [1.0, -1.0]])
    assert np.linalg.eigvalsh(M)[-1] > 0
    assert validate.validate_invariant_ellipsoid(A, B, Pm, 1.0, 1.0).status == INCONCLUSIVE
    # the solver's answer is strictly inside with margin
    r = lmi.smallest_invariant_ellipsoid(A, B, [[1.0]])
    assert r.status == PASS and r.validation.evidence["lmi_max_eig"] <= -validate.LMI_MARGIN


# ----------------------------------------------------------------------------- API hygiene

def test_results_cannot_be_edited():
    b = analysis.certified_bound(DEFAULT.tracking, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.d = 0.215
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.certificate.d_unit = 0.1
    assert analysis.certified_bound(DEFAULT.tracking, 1.0).d == b.d


@pytest.mark.parametrize("tracking,W,field", [
    (DEFAULT.tracking, -1.0, "reference.max_speed"),
    (DEFAULT.tracking, float("inf"), "reference.max_speed"),
    (DEFAULT.tracking, "1", "reference.max_speed"),
    (DEFAULT, 1.0, "tracking"),
])
def test_arguments_are_checked_with_field_names(tracking, W, field):
    with pytest.raises(ParameterError) as exc:
        analysis.certified_bound(tracking, W)
    assert exc.value.field == field
    with pytest.raises(ParameterError):
        tracking_problem(tracking, W)


def test_static_target_is_exact():
    # W = 0: d = 0 (the unit certificate proves W' d_unit for every W' > 0), delta = 0 with
    # exact feed-forward (rho never reaches 0, dphi = dphi0 e^{-kt})
    b = analysis.certified_bound(DEFAULT.tracking, 0.0)
    assert b.status == PASS and b.d == 0.0 and b.delta == 0.0
    nf = analysis.certified_bound(dataclasses.replace(DEFAULT.tracking, feedforward="none"), 0.0)
    assert nf.status == PASS and nf.d == 0.0 and nf.delta == math.pi


def test_build_envelope_returns_a_proposal_only():
    cert = build_envelope(unit(5.0, 5.0))
    assert isinstance(cert, EnvelopeCertificate)
    assert cert.d_unit >= bounds.passthrough_worst_case(5.0, 5.0)[0]


def test_extreme_gain_ratios_are_proved_or_inconclusive_quickly():
    # k / gamma = 1e6 is proved (the line, W / gamma, is the worst case); 1e-6 is beyond the
    # series' reach: inconclusive, never a pass below the exact worst case
    for k, g in ((1e3, 1e-3), (1e-3, 1e3)):
        b = analysis.certified_bound(dataclasses.replace(DEFAULT.tracking, k=k, gamma=g), 1.0)
        worst = bounds.passthrough_worst_case(k, g, 1.0)[0]
        assert b.status == INCONCLUSIVE or b.d >= worst
    assert adversary.simulation_out_of_budget(
        dataclasses.replace(DEFAULT.tracking, k=1e3, gamma=1e-3)) is not None
    assert adversary.simulation_out_of_budget(DEFAULT.tracking) is None


def test_periodic_bang_bang_strategies_stay_below_the_certificate():
    # a short run of the numerical optimiser over periodic bang-bang strategies on the full
    # unicycle (tracking/adversary.optimise_periodic; the long search is
    # benchmarks/bench_adversary.py), without feed-forward (exact feed-forward's worst case is
    # the pass-through, checked below and above)
    tr = dataclasses.replace(DEFAULT.tracking, feedforward="none")
    best = adversary.optimise_periodic(tr, 1.0, starts=1, max_evals=6, seed=1)
    assert math.isfinite(best["limsup_rho"]) and best["evaluations"] >= 6
    assert best["limsup_rho"] <= analysis.certified_bound(tr, 1.0).d
    # flee-and-charge as a periodic strategy reproduces the pass-through worst case
    r = adversary.periodic_run(DEFAULT.tracking, 1.0, [0.0, math.pi], 1.0)
    assert r <= bounds.passthrough_worst_case(5.0, 5.0)[0] * (1 + 1e-6)
    assert r >= 0.99 * bounds.passthrough_worst_case(5.0, 5.0)[0]
