"""The ``tracking`` section of ``check`` (docs/interface.md s. 2)."""

import json
import math

import pytest

from cno_analysis import check
from cno_analysis.params import DEFAULT
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS
from cno_analysis.tracking import bounds
from cno_analysis.check.tracking_section import check_section
from cno_analysis.tracking.analysis import analyse_tracking


@pytest.fixture(scope="module")
def default_section():
    return check_section(DEFAULT)


def test_contract_keys_and_values(default_section):
    d = default_section.data
    assert {"d", "delta", "method"} <= set(d)
    assert isinstance(d["d"], float) and isinstance(d["delta"], float)
    assert isinstance(d["method"], str) and d["method"].startswith("envelope")
    # exact feed-forward (the default): d within 10 % above the exact pass-through worst case
    # (an ODE integration), delta = pi (the reset after a pass; proofs/tracking.md s. 2)
    ref = bounds.passthrough_worst_case(DEFAULT.tracking.k, DEFAULT.tracking.gamma, 1.0)[0]
    assert ref <= d["d"] <= 1.1 * ref
    assert d["delta"] == math.pi
    # the bound that needs "no pass-through" is reported beside, labelled
    assert d["assuming_no_pass_through"]["d"] == bounds.exact_feedforward_bound(
        1.0, DEFAULT.tracking.gamma)[0]
    assert "rho(t) > 0" in d["assuming_no_pass_through"]["assumption"]
    assert d["simulated_worst"]["limsup_rho"] <= d["d"]
    assert d["ratio_certified_to_simulated"] == pytest.approx(
        d["d"] / d["simulated_worst"]["limsup_rho"])
    json.dumps(check.CheckResult("pass", [], {"tracking": d}).to_dict())   # JSON-clean


def test_checks_of_the_default(default_section):
    by = {c.name: c.status for c in default_section.checks}
    assert by["tracking.certificate"] == PASS
    assert by["tracking.analytic"] == PASS
    assert by["tracking.simulation"] == PASS
    # the coupled formation loop is judged by formation.closed_loop (tests/test_closed_loop.py);
    # the small-gain numbers stay in the data, and fail by far for the defaults
    assert "tracking.formation_small_gain" not in by
    assert default_section.data["formation_small_gain"]["holds"] is False
    assert FAIL not in by.values()


def test_run_check_includes_tracking():
    names = [entry[0] for entry in check.PROVIDERS]
    assert names.count("tracking") == 1


@pytest.mark.parametrize("update", [{"sample_period": 0.05}, {"v_max": 2.0}, {"w_max": 3.0}])
def test_no_certificate_claimed_outside_its_scope(update, default_section):
    a = analyse_tracking(DEFAULT.replace(tracking=update), simulate=False)
    assert a.d is None and a.delta is None
    assert a.applicable
    # no key of the section reads as a certificate of this loop: the unsaturated, continuous
    # law's proof (a saturated loop exceeds its d) is kept under a labelled key only
    data = a.to_dict()
    assert data["certificate"]["status"] == INCONCLUSIVE
    assert data["certificate"]["d"] is None and data["certificate"]["delta"] is None
    assert "assuming_unsaturated_continuous" in data["certificate"]["message"]
    assert data["assuming_no_pass_through"] is None
    assert data["formation_small_gain"] is None
    unsat = data["assuming_unsaturated_continuous"]
    assert unsat["status"] == PASS and unsat["d"] == default_section.data["d"]
    assert all(reason in unsat["assumption"] for reason in a.applicable)
    assert default_section.data["assuming_unsaturated_continuous"] is None
    json.dumps(data)


def test_sampled_linear_check_flags_an_unstable_period():
    # the largest stable period for the defaults is 0.2 (tracking.linear); 0.3 is beyond it
    sec = check_section(DEFAULT.replace(tracking={"sample_period": 0.3},
                                        scenario={"dt": 0.01}))
    by = {c.name: c.status for c in sec.checks}
    assert by["tracking.sampled_linear"] == FAIL
    assert by["tracking.certificate"] == INCONCLUSIVE
    assert sec.data["d"] is None
    assert sec.data["linearisation"]["max_stable_sample_period"] == pytest.approx(0.2, rel=1e-5)
    assert math.isfinite(sec.data["linearisation"]["sampled_spectral_radius"])


def test_static_target_bound_is_exact():
    # W = 0 is allowed: the unit certificate gives d = 0 exactly (it proves W' d_unit for every
    # W' > 0), and the analytic check compares with the exact worst case 0
    from cno_analysis.params import DEFAULT
    from cno_analysis.status import PASS
    from cno_analysis.check.tracking_section import check_section

    sec = check_section(DEFAULT.replace(reference={"max_speed": 0.0}))
    by = {c.name: c for c in sec.checks}
    assert by["tracking.certificate"].status == PASS
    assert by["tracking.analytic"].status == PASS, by["tracking.analytic"].detail
    assert sec.data["d"] == 0.0 and sec.data["delta"] == 0.0


def test_closed_forms_kept_per_tracking_section_are_copies_of_a_fresh_computation():
    from cno_analysis.params import DEFAULT
    from cno_analysis.tracking import analysis as checks

    tr = DEFAULT.tracking.__class__(k=3.0, gamma=4.0, sample_period=0.02)
    first = checks._closed_forms(tr, 1.5, True)
    first[1]["line"]["edited"] = True              # a caller's edit must not reach the cache
    again = checks._closed_forms(tr, 1.5, True)
    fresh = checks._compute_closed_forms(tr, 1.5, True)
    assert again[:3] == fresh[:3] and "edited" not in again[1]["line"]


def test_a_static_target_bound_of_zero_is_not_contradicted_by_round_off():
    # reference.max_speed = 0: d = 0; the witnesses end at rho ~ 1e-14 (round-off), which is no
    # contradiction, and the certificate's detail says the unit bound was scaled to W = 0
    from cno_analysis.params import DEFAULT
    from cno_analysis.check.tracking_section import check_section
    sec = check_section(DEFAULT.replace(reference={"max_speed": 0.0}))
    by = {c.name: c for c in sec.checks}
    assert sec.data["d"] == 0.0
    assert by["tracking.simulation"].status == "pass", by["tracking.simulation"].detail
    assert "scaled to |u| <= W = 0: d = W x" in by["tracking.certificate"].detail


def test_the_tail_contraction_tells_a_decay_from_a_cycle():
    import numpy as np

    from cno_analysis.tracking.adversary import Trajectory
    t = np.linspace(0.0, 20.0, 2001)

    def traj(rho):
        z = np.zeros((t.size, 2))
        return Trajectory(t, np.zeros((t.size, 3)), z, z, rho, np.zeros(t.size))
    assert traj(np.exp(-0.5 * t)).tail_contraction() == pytest.approx(np.exp(-0.5 * 3.0), rel=0.01)
    assert traj(1.0 + 0.1 * np.sin(7.0 * t)).tail_contraction() == pytest.approx(1.0, abs=0.01)


def test_the_simulation_check_never_passes_on_a_nan():
    from cno_analysis.check.tracking_section import simulation_check
    assert simulation_check(float("nan"), 0.26, None, "line").status == INCONCLUSIVE
    assert simulation_check(float("nan"), 0.0, 0.1, "line").status == INCONCLUSIVE
    assert simulation_check(0.0, 0.26, None, "line").status == PASS
    assert simulation_check(0.3, 0.26, None, "line").status == FAIL
    assert simulation_check(1e-4, 0.0, 0.1, "line").status == PASS     # still decaying
    assert simulation_check(1e-4, 0.0, 0.9, "line").status == FAIL     # a steady error


def test_a_run_still_settling_above_d_is_inconclusive_a_settled_one_fails():
    from cno_analysis.check.tracking_section import TAIL_SETTLED, simulation_check
    assert simulation_check(0.3, 0.26, 0.9, "circle").status == INCONCLUSIVE   # transient
    assert simulation_check(0.3, 0.26, 1.0, "circle").status == FAIL           # steady, above d
    assert simulation_check(0.3, 0.26, 1.0 - TAIL_SETTLED / 2, "line").status == FAIL
    assert simulation_check(0.2, 0.26, 0.9, "circle").status == PASS


SLOW_LOOP = {"k": 0.001582, "gamma": 0.10526, "feedforward": "exact"}   # 1/k = 632 s


def test_the_witnesses_of_a_slow_loop_settle_before_their_lim_sup_is_read():
    """k = 0.0016, gamma = 0.105 (an independent audit's case): 20-s witnesses read the start-up
    transient as a lim sup (207.65 on a circle, twice the exact worst case over every target,
    99.61), and the check failed a sound d = 101.71. The witnesses now run 20 slowest time
    constants: every circle's lim sup equals its closed-form steady state (rigid rotation, the
    circle closed form of docs/simulator.md) to 1e-4 relative, the tail has settled, and the
    worst stays at or below the pass-through worst case."""
    from cno_analysis.tracking import adversary
    from cno_analysis.check.tracking_section import TAIL_SETTLED
    p = DEFAULT.replace(tracking=SLOW_LOOP, reference={"max_speed": 0.48788})
    tr, W = p.tracking, p.reference.max_speed
    assert adversary.witness_duration(tr) == pytest.approx(adversary.WITNESS_SETTLE / tr.k)
    wc = adversary.worst_case_search(tr, W, n_circles=3)
    for omega, sim, closed in wc.circles:
        assert closed is not None and sim == pytest.approx(closed, rel=1e-4), omega
        assert sim <= W / tr.gamma * (1 + 1e-6)
    sec = check_section(p)
    by = {c.name: c for c in sec.checks}
    assert by["tracking.simulation"].status == PASS, by["tracking.simulation"].detail
    worst_d = sec.data["analytic"]["passthrough_worst_d"]
    assert wc.limsup_rho <= worst_d * (1 + 1e-6)
    line = adversary.fast_run(tr, "line", W, 0.0, duration=adversary.witness_duration(tr))
    assert abs(line.tail_contraction() - 1.0) <= TAIL_SETTLED


def test_a_witness_the_integrator_cannot_finish_leaves_the_certificate_and_says_why():
    """W = 0, k = 0.196 < gamma = 4.62 (audit case): the robot reaches the static target while
    its heading error decays more slowly, the exact feed-forward's bearing rate grows without
    bound and CVODES gives up (CV_TOO_MUCH_WORK). That ended the whole tracking section before;
    now d = 0 stands and the reason is in simulation_skipped."""
    p = DEFAULT.replace(tracking={"k": 0.19564646960610912, "gamma": 4.618591613293277},
                        reference={"max_speed": 0.0})
    sec = check_section(p)
    by = {c.name: c for c in sec.checks}
    assert sec.data["d"] == 0.0 and by["tracking.certificate"].status == PASS
    assert "tracking.simulation" not in by
    assert "did not finish" in sec.data["simulation_skipped"]
