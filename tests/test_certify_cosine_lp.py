"""The cosine-series LP builder of the rho p certificate without feed-forward
(certify/cosine_lp.py): its proposals are proved by the independent checker, sound against
simulated adversaries and closed-form lower bounds, tighter than the SOS program's, and
proved where the SOS program finds none (k / gamma < 0.2)."""

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cno_analysis.certify import cosine_lp, sos
from cno_analysis.certify.problem import TrackingProblem
from cno_analysis.certify.verify import prove
from cno_analysis.params import DEFAULT
from cno_analysis.status import INCONCLUSIVE, PASS
from cno_analysis.tracking import adversary, bounds
from cno_analysis.check.tracking_section import check_section
from cno_analysis.tracking.tolerances import STEADY_RTOL


def unit(k, g):
    return TrackingProblem(float(k), float(g), "none", 1.0)


@settings(max_examples=6)
@given(log_r=st.floats(math.log(0.03), math.log(100.0)),
       log_gamma=st.floats(math.log(0.05), math.log(50.0)))
def test_proposals_are_proved_and_above_the_line_error(log_r, log_gamma):
    gamma = math.exp(log_gamma)
    k = math.exp(log_r) * gamma
    cert, proof, _ = cosine_lp.certify_cosine_lp(unit(k, gamma))
    assert proof is not None and proof.status == PASS, proof and proof.message
    # a target on a straight line at speed W = 1 holds rho = 1 / gamma (dphi = 0): any bound
    # for every target is at least that
    assert proof.d_unit >= 1.0 / gamma * (1 - STEADY_RTOL)
    assert cert.beta_unit == proof.d_unit


@pytest.mark.parametrize("k,g", [(5.0, 5.0), (1.0, 2.0), (10.0, 1.0)])
def test_tighter_than_the_sos_program(k, g):
    lp = cosine_lp.certify_cosine_lp(unit(k, g))[1]
    so = sos.certify_ultimate_bound(unit(k, g)).proof
    assert lp.status == PASS and so.status == PASS
    # measured: 0.604 vs 0.677 (k = gamma = 5), 2.662 vs 3.014, 1.171 vs 1.203
    assert lp.d_unit < so.d_unit


@pytest.mark.parametrize("k,g", [(1.0, 10.0), (0.3, 7.0)])
def test_small_k_over_gamma_is_proved_and_sound_against_the_adversaries(k, g):
    # the SOS program proves nothing here (its rate search stops at 0.02 gamma; these need
    # ~0.02 gamma and less); the simulated worst case (lines, circles, hold-angle and
    # pass-through adversaries, another integrator) must stay below the proved d (measured:
    # d = 5.80 and 64.6)
    by_sos = sos.certify_ultimate_bound(unit(k, g))
    assert by_sos.proof is None or by_sos.proof.status == INCONCLUSIVE
    cert, proof, _ = cosine_lp.certify_cosine_lp(unit(k, g))
    assert proof.status == PASS
    tr = dataclasses.replace(DEFAULT.tracking, k=k, gamma=g, feedforward="none")
    worst = adversary.worst_case_search(tr, 1.0, n_circles=4)
    # and the closed-form steady error of the worst circle (these slow loops' witnesses are
    # still growing at their end, so they fall below it: 4.89 and 29.1 against 4.98 and 34.4)
    circle = bounds.worst_circle(1.0, k, g, False)[0]
    assert proof.d_unit >= max(worst.limsup_rho, circle)


def test_a_tampered_proposal_is_not_proved():
    cert, proof, _ = cosine_lp.certify_cosine_lp(unit(5.0, 5.0))
    assert proof.status == PASS
    # a smaller bound, a faster rate, or another problem: each fails the checker
    for bad in (dataclasses.replace(cert, beta_unit=0.9 * cert.beta_unit),
                dataclasses.replace(cert, rate=1.5 * cert.rate)):
        assert prove(unit(5.0, 5.0), bad).status == INCONCLUSIVE
    assert prove(unit(5.0, 2.0), cert).status == INCONCLUSIVE


def test_exact_feedforward_is_refused():
    with pytest.raises(ValueError, match="feed-forward 'none'"):
        cosine_lp.build_cosine_lp(TrackingProblem(5.0, 5.0, "exact", 1.0))


def test_check_certifies_a_formerly_inconclusive_set():
    p = DEFAULT.replace(tracking={"k": 1.0, "gamma": 10.0, "feedforward": "none"})
    sec = check_section(p)
    by = {c.name: c.status for c in sec.checks}
    assert by["tracking.certificate"] == PASS and by["tracking.simulation"] == PASS
    assert sec.data["certificate"]["kind"] == "rho_p"
    assert sec.data["d"] >= sec.data["simulated_worst"]["limsup_rho"]
    assert sec.data["method"].startswith("rho p: V = rho p(dphi), p a cosine series")


@pytest.mark.parametrize("k,g", [(1e6, 1.0), (1.0, 1e5)])
def test_gains_beyond_both_builders_are_inconclusive_not_an_error(k, g):
    # the LP proposal fails its proof and the SOS program's polynomial fit of the model fails
    # at these gains (it raised ValueError out of check's tracking section before)
    from cno_analysis.tracking.analysis import certified_bound

    tr = dataclasses.replace(DEFAULT.tracking, k=k, gamma=g, feedforward="none")
    b = certified_bound(tr, 1.0)
    assert b.status == INCONCLUSIVE and b.d is None
    assert "cosine LP" in b.message and "SOS program" in b.message   # why, for each builder
