"""SPEC validation and point generation of ``cno-analysis sweep`` (docs/interface.md s. 8).

No Dask here: everything is checked in-process, so these tests are quick.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from cno_analysis.cli import main
from cno_analysis.errors import InputError, ParameterError
from cno_analysis.params import DEFAULT
from cno_analysis.sweep import generate_points, loads
from cno_analysis.sweep.points import point_key, point_params_dict

GRID = """
[sweep]
analyses = ["theorem1", "pair"]
[axes]
"potential.c_r" = { log_range = [0.5, 20.0, 4] }
"potential.l_r" = { range = [0.05, 0.95, 3] }
"formation.n_robots" = { values = [20, 50] }
"""


def test_grid_is_the_product_of_the_axes_first_axis_slowest():
    spec = loads(GRID)
    pts = generate_points(spec)
    assert spec.n_points == len(pts) == 4 * 3 * 2
    c_r = spec.axes[0].values
    # both ends exactly as written, log-spaced: constant ratio between neighbours
    assert c_r[0] == 0.5 and c_r[-1] == 20.0
    ratios = np.diff(np.log(c_r))
    # 1e-13: the values are rounded to 15 significant digits
    assert np.allclose(ratios, math.log(40.0) / 3, rtol=1e-13)
    assert spec.axes[1].values == (0.05, 0.5, 0.95)
    assert [p.values["formation.n_robots"] for p in pts[:2]] == [20, 50]
    assert pts[0].values["potential.c_r"] == pts[5].values["potential.c_r"] == 0.5
    assert pts[6].values["potential.c_r"] == c_r[1]
    assert all(isinstance(p.values["formation.n_robots"], int) for p in pts)
    # the analyses keep check's order whatever the SPEC's order
    assert spec.analyses == ("pair", "theorem1")


def test_keys_follow_the_whole_parameter_set_the_analyses_and_the_code():
    spec = loads(GRID)
    keys = [p.key for p in generate_points(spec)]
    assert len(set(keys)) == len(keys)
    assert keys == [p.key for p in generate_points(loads(GRID))]   # reproducible
    values = generate_points(spec)[0].values
    base_changed = point_params_dict(DEFAULT.replace(tracking={"k": 4.0}), values)
    assert point_key(base_changed, spec.analyses) != keys[0]
    assert point_key(point_params_dict(DEFAULT, values), ("pair",)) != keys[0]
    assert point_key(point_params_dict(DEFAULT, values), spec.analyses,
                     version="other-code") != keys[0]
    assert point_key(point_params_dict(DEFAULT, values), spec.analyses) == keys[0]


@pytest.mark.parametrize("method", ["sobol", "latin"])
def test_samples_lie_in_their_bounds_and_follow_the_seed(method):
    text = f"""
[sweep]
seed = 3
[sampling]
method = "{method}"
samples = 40
bounds = {{ "potential.c_r" = [0.5, 20.0], "tracking.k" = [0.5, 10.0], "formation.n_robots" = [5, 60] }}
log = ["potential.c_r"]
"""
    pts = generate_points(loads(text))
    assert len(pts) == 40
    c_r = np.array([p.values["potential.c_r"] for p in pts])
    k = np.array([p.values["tracking.k"] for p in pts])
    n = [p.values["formation.n_robots"] for p in pts]
    assert c_r.min() >= 0.5 and c_r.max() <= 20.0
    assert k.min() >= 0.5 and k.max() <= 10.0
    assert all(isinstance(x, int) and 5 <= x <= 60 for x in n)
    if method == "latin":
        # Latin hypercube: exactly one sample in each of the 40 equal strata of every axis
        # (c_r's strata are equal in log c_r, since it is sampled in log space)
        for u in ((k - 0.5) / 9.5, np.log(c_r / 0.5) / math.log(40.0)):
            strata = np.minimum((u * 40).astype(int), 39)
            assert sorted(strata) == list(range(40))
    same = generate_points(loads(text))
    assert [p.values for p in same] == [p.values for p in pts]
    other = generate_points(loads(text.replace("seed = 3", "seed = 4")))
    assert [p.values for p in other] != [p.values for p in pts]


BAD = [
    ('[sweep]\nanalyses = ["pair", "tracker"]\n[axes]\n"potential.c_r" = { values = [1.0] }',
     "sweep.analyses[1]"),
    ('[sweep]\nanalyses = []\n[axes]\n"potential.c_r" = { values = [1.0] }', "sweep.analyses"),
    ('[sweep]\nspeed = 1\n[axes]\n"potential.c_r" = { values = [1.0] }', "sweep.speed"),
    ('[sweep]\nseed = -1\n[axes]\n"potential.c_r" = { values = [1.0] }', "sweep.seed"),
    ('[sweep]\ntimeout = 0\n[axes]\n"potential.c_r" = { values = [1.0] }', "sweep.timeout"),
    ('[axes]\n"potential.c_x" = { values = [1.0] }', 'axes."potential.c_x"'),
    ('[axes]\n"tracking.feedforward" = { values = [1.0] }', 'axes."tracking.feedforward"'),
    ('[axes]\n"potential.c_r" = { values = [-1.0, 2.0] }', 'axes."potential.c_r".values'),
    ('[axes]\n"potential.c_r" = { log_range = [-1.0, 2.0, 4] }',
     'axes."potential.c_r".log_range'),
    ('[axes]\n"potential.c_r" = { range = [2.0, 1.0, 4] }', 'axes."potential.c_r".range'),
    ('[axes]\n"potential.c_r" = { range = [1.0, 2.0, 1] }', 'axes."potential.c_r".range[2]'),
    ('[axes]\n"potential.c_r" = { range = [1.0, 2.0] }', 'axes."potential.c_r".range'),
    ('[axes]\n"potential.c_r" = { steps = [1.0, 2.0] }', 'axes."potential.c_r"'),
    ('[axes]\n"formation.n_robots" = { values = [2.5] }', 'axes."formation.n_robots".values[0]'),
    ('[axes]\n"formation.n_robots" = { range = [2, 4, 9] }', 'axes."formation.n_robots".range'),
    ('[axes]\n"potential.l_r" = { values = [0.5, 1.0] }', 'axes."potential.l_r".values'),
    ('[axes]\n"potential.c_r" = { values = [1.0, 1.0] }', 'axes."potential.c_r".values'),
    ("[sweep]\nseed = 0\n", "axes"),
    ('[axes]\n"potential.c_r" = { values = [1.0] }\n[sampling]\nsamples = 4\n'
     'bounds = { "potential.c_r" = [1.0, 2.0] }', "axes"),
    ('[sampling]\nmethod = "halton"\nsamples = 4\nbounds = { "potential.c_r" = [1.0, 2.0] }',
     "sampling.method"),
    ('[sampling]\nbounds = { "potential.c_r" = [1.0, 2.0] }', "sampling.samples"),
    ('[sampling]\nsamples = 0\nbounds = { "potential.c_r" = [1.0, 2.0] }', "sampling.samples"),
    ('[sampling]\nsamples = 4\nbounds = { "potential.c_r" = [2.0, 1.0] }',
     'sampling.bounds."potential.c_r"'),
    ('[sampling]\nsamples = 4\nbounds = { "potential.c_r" = [0.0, 1.0] }',
     'sampling.bounds."potential.c_r"'),
    ('[sampling]\nsamples = 4\nbounds = { "potential.c_r" = [1.0, 2.0] }\nlog = ["tracking.k"]',
     "sampling.log[0]"),
    ('[sampling]\nsamples = 50\nbounds = { "formation.n_robots" = [2, 5] }', "sampling.samples"),
    ('[sweeps]\nseed = 0', "sweeps"),
    ('[sweep]\nanalyses = ["scalability", "scalability.verdict"]\n[axes]\n'
     '"potential.c_r" = { values = [1.0] }', "sweep.analyses"),
    ('[sweep]\nanalyses = ["tracking.analytic", "tracking"]\n[axes]\n'
     '"potential.c_r" = { values = [1.0] }', "sweep.analyses"),
]


@pytest.mark.parametrize("text,field", BAD)
def test_bad_spec_names_the_field(text, field):
    with pytest.raises(ParameterError) as info:
        generate_points(loads(text))
    assert info.value.field == field, str(info.value)
    assert str(info.value).startswith(field + ":")


def test_a_cross_field_rule_between_two_axes_is_left_to_the_point():
    spec = loads('[sweep]\nanalyses = ["pair"]\n[axes]\n'
                 '"potential.l_r" = { values = [0.5, 1.0] }\n'
                 '"potential.l_a" = { values = [1.0, 2.0] }')
    assert spec.n_points == 4   # l_r = l_a = 1.0 is one point, reported as inconclusive
    from cno_analysis.sweep.task import evaluate_point

    p = generate_points(spec)[2]
    assert p.values == {"potential.l_r": 1.0, "potential.l_a": 1.0}
    row = evaluate_point(p.index, p.key, point_params_dict(spec.base, p.values), spec.analyses,
                         60.0)
    assert row["verdict"] == "inconclusive"
    assert "potential.l_r" in row["error"] and "must differ" in row["error"]
    assert row["potential.l_r"] == row["potential.l_a"] == 1.0


def test_base_file_is_read_relative_to_the_spec(tmp_path):
    (tmp_path / "robots.toml").write_text("[potential]\nc_a = 2.0\n")
    spec_path = tmp_path / "s.toml"
    spec_path.write_text('[sweep]\nbase = "robots.toml"\n[axes]\n'
                         '"potential.c_r" = { values = [1.0] }\n')
    from cno_analysis.sweep import load

    assert load(spec_path).base.potential.c_a == 2.0
    (tmp_path / "robots.toml").write_text("[potential]\nc_a = -2.0\n")
    with pytest.raises(ParameterError, match=r"^sweep.base .*potential.c_a: must be > 0"):
        load(spec_path)
    spec_path.write_text('[sweep]\nbase = "missing.toml"\n[axes]\n'
                         '"potential.c_r" = { values = [1.0] }\n')
    with pytest.raises(InputError, match="sweep.base: .*no such file"):
        load(spec_path)


@pytest.mark.parametrize("text,field", [BAD[0], BAD[7], BAD[19]])
def test_cli_bad_spec_is_one_line_and_exit_2(tmp_path, text, field):
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "cno_analysis", "sweep", str(spec),
                           "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()   # refused before any work


def test_cli_bad_options_exit_2(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[axes]\n"potential.c_r" = { values = [1.0] }\n')
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec), "--workers", "0"])
    assert info.value.code == 2
    assert "--workers" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "file")]) == 2
    assert "--out" in capsys.readouterr().err


def test_a_too_deeply_nested_spec_is_one_line_exit_2(tmp_path):
    # the same rule as parameter files: tomllib recurses, a RecursionError is bad input
    import subprocess
    import sys

    spec = tmp_path / "deep.toml"
    spec.write_text("x = " + "[" * 600 + "]" * 600 + "\n")
    r = subprocess.run([sys.executable, "-m", "cno_analysis", "sweep", str(spec), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "nested too deeply" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_grid_too_large_is_refused_before_its_values_are_checked(monkeypatch):
    # two axes of 1e5 values: 1e10 points; validating the first axis's values alone took 15 s
    from cno_analysis.sweep import spec
    checked = []
    monkeypatch.setattr(spec, "_check_value", lambda *a: checked.append(a))
    text = ('[axes]\n"potential.c_a" = { range = [0.5, 2.0, 100000] }\n'
            '"potential.c_r" = { range = [0.5, 2.0, 100000] }\n')
    with pytest.raises(ParameterError, match=f"at most {spec.MAX_POINTS} points"):
        loads(text)
    assert checked == []
