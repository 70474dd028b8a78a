"""Parameter validation: every rule of docs/interface.md s. 1 and 3, and TOML round trips."""

from __future__ import annotations

import math

import pytest

from cno_analysis import params
from cno_analysis.errors import InputError, ParameterError


def test_default_is_the_papers_fig5_set():
    p = params.DEFAULT.potential
    # Fig. 5 caption: l_a = 1, c_a = 1, l_r = 1/10, c_r = 1.
    assert (p.l_a, p.c_a, p.l_r, p.c_r) == (1.0, 1.0, 0.1, 1.0)
    assert params.load(None) is params.DEFAULT


def test_round_trip_through_toml():
    p = params.DEFAULT.replace(
        potential={"sensing_distance": math.inf},
        reference={"type": "waypoints", "points": [[0, 0], [1, 2], [3, 3]]},
        obstacles=[{"type": "circle", "center": [1, 1], "radius": 0.2},
                   {"type": "rectangle", "min": [0, 0], "max": [1, 2]}],
        scenario={"initial_state": [[0, 0, 0], [1, 0, 0.5]]},
    )
    assert p.formation.n_robots == 2
    assert params.loads(params.to_toml(p)) == p


def test_partial_file_keeps_defaults():
    p = params.loads("[potential]\nc_r = 2.0\n")
    assert p.potential.c_r == 2.0 and p.potential.l_r == 0.1 and p.tracking == params.TrackingParams()


BAD = [
    ("[potential]\nl_r = -0.1\n", "potential.l_r", "must be > 0"),
    ("[potential]\nl_r = 0\n", "potential.l_r", "must be > 0"),
    ("[potential]\nc_a = nan\n", "potential.c_a", "must not be NaN"),
    ("[potential]\nc_a = inf\n", "potential.c_a", "must be finite"),
    ("[potential]\nc_a = \"1\"\n", "potential.c_a", "must be a number"),
    ("[potential]\nc_a = true\n", "potential.c_a", "must be a number"),
    ("[potential]\nl_r = 1.0\n", "potential.l_r", "must differ from potential.l_a"),
    ("[potential]\nsensing_distance = -1\n", "potential.sensing_distance", "must be > 0"),
    ("[potential]\nl_rr = 0.1\n", "potential.l_rr", "did you mean 'l_r'"),
    ("[potental]\n", "potental", "did you mean 'potential'"),
    ("[tracking]\nk = 0\n", "tracking.k", "must be > 0"),
    ("[tracking]\ngamma = -5\n", "tracking.gamma", "must be > 0"),
    ("[tracking]\nfeedforward = \"exakt\"\n", "tracking.feedforward", "did you mean 'exact'"),
    ("[tracking]\nv_max = 0\n", "tracking.v_max", "must be > 0"),
    ("[tracking]\nw_max = -inf\n", "tracking.w_max", "must be > 0"),
    ("[tracking]\nsample_period = -0.1\n", "tracking.sample_period", "must be >= 0"),
    ("[formation]\nalpha1 = 0\n", "formation.alpha1", "must be > 0"),
    ("[formation]\nalpha2 = -1\n", "formation.alpha2", "must be >= 0"),
    ("[formation]\nn_robots = 0\n", "formation.n_robots", "must be >= 1"),
    ("[formation]\nn_robots = 2.5\n", "formation.n_robots", "must be an integer"),
    ("[formation]\nrobot_radius = -0.01\n", "formation.robot_radius", "must be >= 0"),
    ("[reference]\nmax_speed = -1\n", "reference.max_speed", "must be >= 0"),
    ("[reference]\ntype = \"spiral\"\n", "reference.type", "must be one of"),
    ("[reference]\nposition = [1.0]\n", "reference.position", "list of 2 numbers"),
    ("[reference]\nradius = 0\n", "reference.radius", "must be > 0"),
    ("[reference]\npoints = []\n", "reference.points", "at least 1"),
    ("[scenario]\ndt = 0\n", "scenario.dt", "must be > 0"),
    ("[scenario]\nduration = 1\ndt = 2\n", "scenario.dt", "must be <= scenario.duration"),
    ("[scenario]\nseed = -1\n", "scenario.seed", "must be >= 0"),
    ("[scenario]\ninitial_state = [[0, 0]]\n", "scenario.initial_state[0]", "list of 3 numbers"),
    ("[scenario]\ninitial_region = [1, 0, 0, 1]\n", "scenario.initial_region", "xmin < xmax"),
    ("[formation]\nn_robots = 3\n[scenario]\ninitial_state = [[0, 0, 0]]\n", "formation.n_robots",
     "must equal the 1 rows"),
    ("[leader]\nenabled = 1\n", "leader.enabled", "true or false"),
    ("[[obstacles]]\ntype = \"circle\"\ncenter = [0, 0]\n", "obstacles[0].radius", "is required"),
    ("[[obstacles]]\ntype = \"rectangle\"\nmin = [0, 0]\nmax = [0, 1]\n", "obstacles[0].max", "must exceed"),
    ("[[obstacles]]\ntype = \"triangle\"\n", "obstacles[0].type", "must be one of"),
    ("[[obstacles]]\ntype = \"circle\"\ncenter = [0, 0]\nradius = 1\nmin = [0, 0]\n", "obstacles[0].min",
     "not used"),
    ("[obstacle_avoidance]\nmode = \"literally\"\n", "obstacle_avoidance.mode", "must be one of"),
    ("[obstacle_avoidance]\nangle_range = [3, 2]\n", "obstacle_avoidance.angle_range", "low <= high"),
    ("[obstacle_avoidance]\ndetection_distance = -1\n", "obstacle_avoidance.detection_distance", ">= 0"),
    ("potential = 3\n", "potential", "must be a table"),
    ("[formation]\nn_robots = 1000000000000\n", "formation.n_robots", "must be <= 1000000"),
    ("[scenario]\ninitial_state = [[0, 0, 0], [1e200, 0, 0]]\n", "scenario.initial_state[1]",
     "within +-1e+06"),
    ("[scenario]\ninitial_region = [-1e9, 1e9, 0, 1]\n", "scenario.initial_region",
     "within +-1e+06"),
    ("[scenario]\nduration = 0.005\n", "scenario.dt", "got 0.01"),
    ("[scenario]\nduration = 1e12\n", "scenario.duration", "at most 1e+08 steps"),
    # the reference is a position too: at 1e300 it was accepted and analysed as a saddle of Phi
    ("[reference]\nposition = [1e300, -1e300]\n", "reference.position", "within +-1e+06"),
    ("[reference]\ncenter = [0, 2e6]\n", "reference.center", "within +-1e+06"),
    ("[reference]\ntype = \"waypoints\"\npoints = [[0, 0], [1e7, 0]]\n", "reference.points[1]",
     "within +-1e+06"),
    ("[reference]\nradius = 1e300\n", "reference.radius", "at most 1e+06"),
]


@pytest.mark.parametrize("text, field, rule", BAD, ids=[b[1] + ":" + b[2][:12] for b in BAD])
def test_bad_values_name_field_value_and_rule(text, field, rule):
    with pytest.raises(ParameterError) as info:
        params.loads(text)
    assert info.value.field == field
    message = str(info.value)
    assert message.startswith(field + ":") and rule in message and ", got " in message


def test_the_coordinate_bound_itself_is_accepted():
    p = params.loads("[reference]\nposition = [1e6, -1e6]\ncenter = [-1e6, 0]\nradius = 1e6\n")
    assert p.reference.position == (1e6, -1e6) and p.reference.radius == 1e6


@pytest.mark.parametrize("depth", [3, 400, 600, 5000])
def test_deeply_nested_values_are_refused_in_one_short_line(depth):
    # 600 nested arrays made tomllib raise RecursionError (a traceback, exit 1)
    text = "[potential]\nc_a = " + "[" * depth + "]" * depth + "\n"
    with pytest.raises(InputError) as info:
        params.loads(text, source="deep.toml")
    message = str(info.value)
    assert "\n" not in message and len(message) < 300
    assert message.startswith(("potential.c_a: must be a number", "deep.toml: malformed TOML"))


def test_a_long_value_is_cut_in_the_message():
    with pytest.raises(ParameterError) as info:
        params.loads("[potential]\nc_a = \"" + "x" * 5000 + "\"\n")
    assert len(str(info.value)) < 200 and "(5002 characters)" in str(info.value)
    assert info.value.value == "x" * 5000     # the value itself is kept whole


def test_malformed_and_missing_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[potential\n")
    with pytest.raises(InputError, match="malformed TOML"):
        params.load(bad)
    with pytest.raises(InputError, match="no such file"):
        params.load(tmp_path / "absent.toml")
    with pytest.raises(InputError, match="is a directory"):
        params.load(tmp_path)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="cannot read"):
        params.load(binary)


def test_a_leading_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf[potential]\nc_a = 1.5\n")
    assert params.load(f).potential.c_a == 1.5


def test_the_simulator_diverges_where_params_stop_accepting_positions():
    from cno_analysis.simulate import tolerances

    assert tolerances.DIVERGENCE_BOUND == params.COORDINATE_BOUND
