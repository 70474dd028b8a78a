"""``cno-analysis prove``: every claim script runs, and each verdict is checked against a
computation made here, independently of the script (a finite difference, a closed form, a
numpy re-implementation, a re-measurement of the simulated trajectory).

The scripts run once per session (``prove.run_all``, two at a time); each test reads one
verdict. A verdict that changes makes its test fail: that is the point.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cno_analysis import prove
from cno_analysis.params import DEFAULT

# Expected verdicts, and where each comes from (proofs/claims.md; derivations cited there).
EXPECTED = {
    "eq6_eq7_consistency": prove.REFUTED,    # proofs/theorem1.md s. 1: repulsive sign flipped
    "theorem1": prove.HOLDS_UNDER,           # proofs/theorem1.md s. 4-5: pair only, r* < s_d
    "fig3_final_point": prove.REFUTED,       # the robot settles near (0.45, -0.45)
    "remark1_bounded_pd": prove.HOLDS_UNDER,  # |P_o| = |P_i| under eq. 8 as printed
    "eq5_ultimate_bounds": prove.HOLDS_UNDER,  # needs bounded |dP_d/dt|, exact feed-forward
    "eq8_frame_dependence": prove.REFUTED,   # desired point moves by alpha2 R b
    "obstacle_avoidance": prove.REFUTED,     # robots enter obstacles (examples/obstacles.toml)
    "path_following": prove.HOLDS_UNDER,     # finite horizon only
    "leader_following": prove.HOLDS_UNDER,
    "flocking": prove.HOLDS_UNDER,
    "flexibility": prove.REFUTED,            # robots enter the tunnel's walls
    "scalability": prove.REFUTED,            # Fig. 5 set is catastrophic (c_r l_r < c_a l_a)
    "safe_separation": prove.REFUTED,        # equilibrium spacing < 2 robot_radius at some N
}


@pytest.fixture(scope="session")
def result():
    return prove.run_all(jobs=2)


@pytest.fixture(scope="session")
def claims(result):
    return result.by_id()


def test_every_script_ran_and_every_claim_of_claims_md_has_one(result):
    ids = prove.claim_ids()
    assert [r.id for r in result.runs] == ids
    assert set(ids) == set(EXPECTED)
    assert result.all_ran, [(r.id, r.message) for r in result.runs if not r.ran]


def test_json_is_the_contract_schema(result):
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["schema"] == "cno-analysis/prove/1"
    for c in d["claims"]:
        assert set(c) >= {"id", "statement", "verdict", "condition", "evidence"}
        assert c["verdict"] in prove.VERDICTS
        assert (c["condition"] is not None) == (c["verdict"] == prove.HOLDS_UNDER)
        if c["verdict"] == prove.REFUTED:
            assert "counterexample" in c["evidence"]


def test_json_follows_the_shipped_schema(result):
    from cno_analysis import schemas

    schemas.validate(json.loads(json.dumps(result.to_dict(), allow_nan=False)), "prove")


@pytest.mark.parametrize("cid", sorted(EXPECTED))
def test_verdict(claims, cid):
    assert claims[cid].verdict == EXPECTED[cid], claims[cid].summary


def test_eq6_eq7_counterexample_by_finite_differences(claims):
    from cno_analysis.model import symbolic as sym

    cx = claims["eq6_eq7_consistency"].evidence["counterexample"]
    d = np.array(cx["relative_position"])
    theta = [cx["parameters"][k] for k in ("c_a", "l_a", "c_r", "l_r")]
    u6 = sym.pair_potential_eq6_printed()
    h = 1e-6
    grad = np.array([(float(u6(d + h * e, theta)) - float(u6(d - h * e, theta))) / (2 * h)
                     for e in np.eye(2)])
    np.testing.assert_allclose(cx["minus_grad_eq6"], -grad, rtol=1e-7, atol=1e-9)
    # eq. 7 as printed, typed from the paper: -2 c_a/l_a e^{-r^2/l_a} d + 2 c_r/l_r e^{-r^2/l_r} d
    c_a, l_a, c_r, l_r = theta
    r2 = d @ d
    f7 = (-2 * c_a / l_a * math.exp(-r2 / l_a) + 2 * c_r / l_r * math.exp(-r2 / l_r)) * d
    np.testing.assert_allclose(cx["eq7"], f7, rtol=1e-12)
    assert np.linalg.norm(f7 + grad) > 1.0


def test_theorem1_cutoff_counterexample_and_four_robots(claims):
    ev = claims["theorem1"].evidence
    p = ev["cutoff_counterexample"]["parameters"]
    # closed form of r* (proofs/theorem1.md s. 2), evaluated here
    r_star = math.sqrt(p["l_a"] * p["l_r"] * math.log(p["c_r"] * p["l_a"] / (p["c_a"] * p["l_r"]))
                       / (p["l_a"] - p["l_r"]))
    assert r_star > p["sensing_distance"]
    assert ev["grid"]["disagreements"] == []
    more = ev["more_robots"]
    if more.get("available"):
        dist = np.array(more["sensed_pair_distances"])
        assert dist.max() - dist.min() > 0.05 * r_star  # four robots cannot all sit at r*


def test_remark1_force_bound_by_numpy(claims):
    ev = claims["remark1_bounded_pd"].evidence
    pot = DEFAULT.potential
    r = np.linspace(0.0, 5.0, 200001)
    f = 2 * r * (pot.c_r / pot.l_r * np.exp(-r ** 2 / pot.l_r)
                 - pot.c_a / pot.l_a * np.exp(-r ** 2 / pot.l_a))
    assert ev["max_pair_force_grid"] == pytest.approx(np.abs(f).max(), rel=1e-4)
    assert np.abs(f).max() <= ev["max_pair_force_closed_form_bound"]
    for row in ev["eq8_offset_literal"]["examples"]:
        assert row["norm_P_o"] == pytest.approx(row["norm_P"], rel=1e-12)


def test_eq5_bounds_against_the_pass_through_worst_case(claims):
    # proofs/tracking.md s. 2: the exact worst case over every target is the pass-through
    # envelope (an ODE integration, recomputed here), above W/gamma; delta is pi
    from cno_analysis.tracking.bounds import passthrough_worst_case

    for row in claims["eq5_ultimate_bounds"].evidence["exact_feedforward"]:
        worst = passthrough_worst_case(row["k"], row["gamma"], row["W"])[0]
        assert worst > row["W"] / row["gamma"]
        assert worst * (1 - 1e-9) <= row["d"] <= 1.1 * worst
        assert row["d_simulated_passthrough"] <= row["d"]
        assert row["delta"] == math.pi


def test_eq8_gap_is_alpha2_R_b(claims):
    ev = claims["eq8_frame_dependence"].evidence
    s = ev["situation"]
    th = s["theta"]
    R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])  # eq. 8
    np.testing.assert_allclose(ev["desired_point_gap_literal"],
                               s["alpha2"] * R @ np.array(s["frame_shift_b"]), rtol=1e-12)
    assert np.linalg.norm(ev["desired_point_gap_direction"]) < 1e-12
    sim = ev["simulation"]
    assert sim["direction"]["max_final_position_gap"] < 1e-8
    assert sim["literal"]["max_final_position_gap"] > 0.1


def _fig3_force(P, pot, neighbours):
    f = np.zeros(2)
    for q in neighbours:
        d = P - q
        r2 = d @ d
        if r2 < pot.sensing_distance ** 2:
            f += 2 * (pot.c_r / pot.l_r * math.exp(-r2 / pot.l_r)
                      - pot.c_a / pot.l_a * math.exp(-r2 / pot.l_a)) * d
    return f


def test_fig3_counterexample_by_an_independent_integration(claims):
    cx = claims["fig3_final_point"].evidence["counterexample"]
    pot = DEFAULT.potential
    nb = np.array([[0.0, 0.0], [0.45, 0.0], [0.0, -0.45]])  # Sec. 3.1
    sol = solve_ivp(lambda t, P: _fig3_force(P, pot, nb), (0.0, 200.0), cx["start"],
                    rtol=1e-10, atol=1e-12)
    end = sol.y[:, -1]
    np.testing.assert_allclose(end, cx["final"], atol=1e-5)
    assert math.dist(end, (0.5, 0.5)) > 0.1


def test_scalability_counterexample(claims):
    ev = claims["scalability"].evidence
    pot = DEFAULT.potential
    # integral of u over the plane, closed form pi (c_r l_r - c_a l_a) (proofs/scalability.md)
    assert math.pi * (pot.c_r * pot.l_r - pot.c_a * pot.l_a) < 0
    assert ev["fig5_set"]["integral_u_quadrature"] == pytest.approx(
        math.pi * (pot.c_r * pot.l_r - pot.c_a * pot.l_a), rel=1e-8)
    spacing = ev["counterexample"]["median_nearest_spacing"]
    keys = sorted(spacing, key=int)
    assert spacing[keys[-1]] < 0.5 * spacing[keys[0]]
    ours = ev["h_stable_set"]["spacing_vs_n_no_pull"]["points"]
    assert ours[-1]["median_nearest_spacing"] > 0.7 * ours[0]["median_nearest_spacing"]


def test_safe_separation_counterexample_distance(claims):
    cx = claims["safe_separation"].evidence["counterexample"]
    a, b = np.array(cx["positions"])
    assert np.linalg.norm(a - b) == pytest.approx(cx["distance"], rel=1e-12)
    assert np.linalg.norm(a - b) < 2 * DEFAULT.formation.robot_radius


def test_safe_separation_counterexample_is_a_rest_formation(claims):
    """The counterexample is stationary and has no descent direction: own numpy gradient and
    Hessian of Phi = sum |P_i - P_r|^2 / (2 alpha1) + sum_{|d| < s_d} u(|d|) (eq. 10 at rest)."""
    cx = claims["safe_separation"].evidence["counterexample"]
    assert cx["stability"] != "saddle" and cx["hessian_negative_eigenvalues"] == 0
    P = np.array(cx["all_positions"])
    pot, a1 = DEFAULT.potential, DEFAULT.formation.alpha1
    n = len(P)
    g = P / a1
    H = np.kron(np.eye(n), np.eye(2) / a1)
    for i in range(n):
        for j in range(i + 1, n):
            d = P[i] - P[j]
            r2 = d @ d
            if r2 >= pot.sensing_distance ** 2:
                continue
            er, ea = np.exp(-r2 / pot.l_r), np.exp(-r2 / pot.l_a)
            # u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} as a function of d: grad and Hessian
            a = -2 * pot.c_r / pot.l_r * er + 2 * pot.c_a / pot.l_a * ea
            b = 4 * pot.c_r / pot.l_r ** 2 * er - 4 * pot.c_a / pot.l_a ** 2 * ea
            gd, Hd = a * d, a * np.eye(2) + b * np.outer(d, d)
            g[i] += gd
            g[j] -= gd
            for (p, q, sgn) in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
                H[2 * p:2 * p + 2, 2 * q:2 * q + 2] += sgn * Hd
    assert np.max(np.abs(g)) < 1e-6           # the toolkit's residual is ~1e-8
    lam = np.linalg.eigvalsh(H)
    # no descent direction beyond round-off (its soft modes are ~1e-7, the ring rotations)
    assert lam.min() > -1e-6 * lam.max()


def _inside(P, obstacles):
    """Robot positions strictly inside any obstacle, by plain geometry (not the simulator's)."""
    out = np.zeros(P.shape[:-1], dtype=bool)
    for ob in obstacles:
        if ob.type == "circle":
            out |= np.linalg.norm(P - np.asarray(ob.center), axis=-1) < ob.radius
        else:
            out |= np.all((P > np.asarray(ob.min)) & (P < np.asarray(ob.max)), axis=-1)
    return out


@pytest.mark.parametrize("cid", ["obstacle_avoidance", "flexibility"])
def test_intrusions_re_measured_on_the_trajectory(claims, cid):
    from cno_analysis import params
    from cno_analysis.simulate import simulate

    cx = claims[cid].evidence["counterexample"]
    p = params.load(cx["scenario"])
    p = p.replace(scenario={"seed": cx["seed"]})
    r = simulate(p)
    assert _inside(r.state[:, :, :2], p.obstacles).any()


def test_flocking_evidence_is_consistent(claims):
    ev = claims["flocking"].evidence
    assert all(run["components"] == 1 for run in ev["runs"])
    assert max(ev["median_spacing_rel_diff"]) <= 0.05
    assert ev["equilibrium"]["status"] == "converged"


def test_path_following_centroid_error_bounded_by_rho(claims):
    ev = claims["path_following"].evidence
    # sum_i F_i = 0 (symmetric sensing), so mean P_d = P_r and |centroid - P_r| <= max rho
    assert ev["max_centroid_error"] <= ev["max_rho_after_transient"] + 1e-9
    assert ev["max_reference_speed"] == pytest.approx(
        max(math.hypot(1.0, 2 * t * math.cos(t * t)) for t in np.linspace(0, ev["horizon"], 20001)))


def test_runner_records_a_failing_script_as_not_run(tmp_path):
    (tmp_path / "claims.md").write_text("## `good` a claim\n\n## `bad` another\n")
    (tmp_path / "claim_good.py").write_text(textwrap.dedent("""
        from cno_analysis.prove import ClaimVerdict, emit
        emit(ClaimVerdict("good", "s", "holds-under", "c", {"x": 1}))
    """))
    (tmp_path / "claim_bad.py").write_text("raise SystemExit('boom')\n")
    res = prove.run_all(tmp_path, jobs=1)
    assert [r.id for r in res.runs] == ["good", "bad"]
    assert not res.all_ran
    assert res.by_id()["good"].verdict == prove.HOLDS_UNDER
    assert res.by_id()["bad"].verdict == prove.INCONCLUSIVE
    assert "boom" in res.by_id()["bad"].evidence["reason"]


def test_a_listed_claim_without_a_script_is_inconclusive_not_dropped(tmp_path):
    (tmp_path / "claims.md").write_text("## `good` a claim\n\n## `gone` another\n")
    (tmp_path / "claim_good.py").write_text(textwrap.dedent("""
        from cno_analysis.prove import ClaimVerdict, emit
        emit(ClaimVerdict("good", "s", "holds-under", "c", {"x": 1}))
    """))
    res = prove.run_all(tmp_path, jobs=1)
    assert [r.id for r in res.runs] == ["good", "gone"] and not res.all_ran
    assert res.by_id()["gone"].verdict == prove.INCONCLUSIVE
    assert "claim_gone.py is missing" in res.by_id()["gone"].evidence["reason"]
    assert "under c" in prove.format_table(res)


@pytest.mark.parametrize("kwargs", [
    dict(verdict="holds-under", condition=None, evidence={}),
    dict(verdict="holds", condition="x", evidence={}),
    dict(verdict="refuted", condition=None, evidence={}),
    dict(verdict="inconclusive", condition=None, evidence={}),
    dict(verdict="maybe", condition=None, evidence={}),
])
def test_verdict_must_carry_what_it_claims(kwargs):
    with pytest.raises(ValueError):
        prove.ClaimVerdict("x", "s", **kwargs)


def test_cli_prove_json_and_exit_code(tmp_path, monkeypatch):
    from cno_analysis import cli

    (tmp_path / "claims.md").write_text("## `good` a claim\n")
    (tmp_path / "claim_good.py").write_text(
        "from cno_analysis.prove import ClaimVerdict, emit\n"
        "emit(ClaimVerdict('good', 's', 'refuted', None, {'counterexample': {'n': 2}}))\n")
    monkeypatch.setattr(prove, "proofs_dir", lambda: tmp_path)
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(f"""
        import sys, pathlib
        from cno_analysis import prove, cli
        prove.proofs_dir = lambda: pathlib.Path({str(tmp_path)!r})
        sys.exit(cli.main(["prove", "--json"]))
    """)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["schema"] == "cno-analysis/prove/1"
    assert d["claims"][0]["verdict"] == "refuted"
    (tmp_path / "claims.md").write_text("## `good` a claim\n\n## `bad` x\n")
    (tmp_path / "claim_bad.py").write_text("import sys; sys.exit(3)\n")
    assert cli.main(["prove"]) == 1


def test_missing_proofs_directory_is_bad_input(tmp_path, monkeypatch):
    from cno_analysis import cli

    monkeypatch.setattr(prove, "proofs_dir", lambda: tmp_path / "nowhere")
    assert cli.main(["prove"]) == 2
