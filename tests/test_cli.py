"""The command line through a subprocess, as users and CI call it (docs/interface.md s. 1-2)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from .test_params import BAD


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cno_analysis", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_check_default_json_schema_and_exit_code():
    r = run("check", "--json")
    out = json.loads(r.stdout)
    assert out["schema"] == "cno-analysis/check/1"
    assert out["verdict"] in ("pass", "fail", "inconclusive")
    assert r.returncode == (0 if out["verdict"] == "pass" else 1)
    for key in ("audit", "pair", "theorem1"):
        assert key in out
    assert out["audit"]["eq6_matches_eq7"] is False
    assert set(out["pair"]) >= {"exists", "spacing", "stable", "hessian_eigenvalues",
                                "sensed_at_equilibrium"}
    assert set(out["theorem1"]) >= {"printed", "derived"}
    for c in out["checks"]:
        assert set(c) == {"name", "status", "detail"} and c["status"] in ("pass", "fail", "inconclusive")
    statuses = {c["status"] for c in out["checks"]}
    expected = "fail" if "fail" in statuses else ("inconclusive" if "inconclusive" in statuses else "pass")
    assert out["verdict"] == expected


def test_check_table_output(tmp_path):
    f = tmp_path / "weak.toml"
    f.write_text("[potential]\nc_r = 0.05\n")   # c_r l_a < c_a l_r: no pair equilibrium
    r = run("check", str(f))
    assert r.returncode == 1
    assert "pair.equilibrium" in r.stdout and "fail" in r.stdout and "verdict: fail" in r.stdout
    r = run("check", str(f), "--json")
    out = json.loads(r.stdout)
    assert out["pair"]["exists"] is False and out["pair"]["spacing"] is None
    assert out["theorem1"] == {**out["theorem1"], "printed": False, "derived": False}


@pytest.mark.parametrize("text, field, rule", BAD, ids=[b[1] + ":" + b[2][:12] for b in BAD])
def test_bad_input_exit_2_one_line_no_traceback(tmp_path, text, field, rule):
    f = tmp_path / "p.toml"
    f.write_text(text)
    r = run("check", str(f), "--json")
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and rule in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_file_and_bad_usage(tmp_path):
    r = run("check", str(tmp_path / "nope.toml"))
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr
    r = run("check", "--jsn")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = run()
    assert r.returncode == 2


def test_check_progress_lines_only_when_asked():
    from cno_analysis import check, params

    lines = []
    quick = [("audit", check.audit_section.section), ("pair", check.pair_section.pair_section)]
    check.run_check(params.DEFAULT, providers=quick, progress=lines.append)
    assert lines == ["[1/2] audit ...", "[2/2] pair ..."]
    # Through a pipe (not a terminal) stderr stays silent.
    r = run("check", "--json")
    assert r.stderr == ""


@pytest.mark.parametrize("command", ["check", "simulate", "report", "repair"])
def test_a_sample_period_that_is_no_multiple_of_dt_is_refused_by_every_command(tmp_path,
                                                                                command):
    # the zero-order hold lasts whole steps: every command that simulates the scenario
    # refuses the set before any work, with one line
    f = tmp_path / "p.toml"
    f.write_text("[tracking]\nsample_period = 0.005\n[formation]\nn_robots = 2\n")
    extra = ["--out", str(tmp_path / "out")] if command in ("simulate", "report") else []
    p = run(command, str(f), *extra)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
    assert "tracking.sample_period: must be 0 or a positive whole multiple of scenario.dt" \
        in p.stderr
    assert not (tmp_path / "out").exists()


def test_solver_chatter_stays_off_stderr_through_a_pipe(tmp_path):
    # a static target without feed-forward drives the CVODES witnesses into CV_TOO_MUCH_WORK;
    # SUNDIALS printed "At t = ..., mxstep steps taken" on stderr (the analysis reports the
    # failure itself)
    f = tmp_path / "p.toml"
    f.write_text('[reference]\nmax_speed = 0.0\n[tracking]\nfeedforward = "none"\n')
    p = run("check", str(f), "--json")
    assert p.returncode in (0, 1)
    json.loads(p.stdout)
    assert p.stderr == ""


def test_a_sensing_distance_past_1e154_checks_as_inf_does_and_quietly(tmp_path):
    # s_d ** 2 raised OverflowError in the formation and scalability analyses, and starts at
    # the cut-off scale (1e300) overflowed Phi; s_d beyond every other scale is inf in effect
    out = {}
    for name, s_d in (("huge", "1e300"), ("inf", "inf")):
        f = tmp_path / f"{name}.toml"
        f.write_text(f"[potential]\nsensing_distance = {s_d}\n[formation]\nn_robots = 5\n")
        p = run("check", str(f), "--json")
        assert p.stderr == "", p.stderr
        out[name] = json.loads(p.stdout)
    assert [c["status"] for c in out["huge"]["checks"]] == \
        [c["status"] for c in out["inf"]["checks"]]
    assert out["huge"]["formation"]["min_spacing"] == out["inf"]["formation"]["min_spacing"]
