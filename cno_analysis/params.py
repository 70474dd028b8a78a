"""Parameter sets: frozen dataclasses, TOML in and out, and all validation (docs/interface.md s. 1).

No numerics live here. Every rule of docs/interface.md s. 1 is enforced in one place, :func:`from_dict`,
which raises :class:`~cno_analysis.errors.ParameterError` naming the field, the value and the
rule. The default :class:`Params` is the paper's flocking set (Fig. 5: l_a = 1, c_a = 1,
l_r = 1/10, c_r = 1) with our choices for what the paper leaves open (README, "Parameters the
paper does not give").
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InputError, ParameterError

__all__ = [
    "MAX_ROBOTS",
    "COORDINATE_BOUND",
    "MAX_STEPS",
    "PotentialParams",
    "TrackingParams",
    "FormationParams",
    "ReferenceParams",
    "ScenarioParams",
    "LeaderParams",
    "Obstacle",
    "ObstacleAvoidanceParams",
    "Params",
    "DEFAULT",
    "load",
    "loads",
    "from_dict",
    "to_dict",
    "to_toml",
    "require_params",
    "require_section",
]

INF = math.inf


#: Largest swarm accepted (the simulator is built and benchmarked to 1e5 robots; 1e6 take about
#: 5 GiB); beyond it arrays of the state alone exhaust this machine.
MAX_ROBOTS = 1_000_000
#: |x|, |y| of given positions: the simulator treats states beyond this as diverged
#: (``simulate.tolerances.DIVERGENCE_BOUND`` is this number).
COORDINATE_BOUND = 1e6
#: Longest run accepted, in steps of ``scenario.dt`` (1e8 steps of 20 robots take hours here).
MAX_STEPS = 10**8

@dataclass(frozen=True)
class PotentialParams:
    """Gaussian attraction/repulsion of (eq. 6-7), repulsive sign as in (eq. 7).

    u(r) = c_r exp(-r^2/l_r) - c_a exp(-r^2/l_a); robots interact only within ``sensing_distance``.
    """

    c_a: float = 1.0
    l_a: float = 1.0
    c_r: float = 1.0
    l_r: float = 0.1
    sensing_distance: float = 2.0


@dataclass(frozen=True)
class TrackingParams:
    """Tracking law of (eq. 4): v = gamma rho cos(dphi), w = k dphi + dphi_d/dt."""

    k: float = 5.0
    gamma: float = 5.0
    feedforward: str = "exact"
    v_max: float = INF
    w_max: float = INF
    sample_period: float = 0.0


@dataclass(frozen=True)
class FormationParams:
    """Desired point of (eq. 10): P_d = P_r + alpha1 F_i + s_oi alpha2 P_oi."""

    alpha1: float = 0.5
    alpha2: float = 0.5
    n_robots: int = 20
    robot_radius: float = 0.05


@dataclass(frozen=True)
class ReferenceParams:
    """The reference P_r(t) of (eq. 10) and the speed bound used by the tracking bounds (eq. 5)."""

    max_speed: float = 1.0
    type: str = "static"
    position: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] = (1.0, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    omega: float = 0.5
    points: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 0.0))
    speed: float = 1.0


@dataclass(frozen=True)
class ScenarioParams:
    """Simulation set-up (docs/interface.md s. 1, scenario sections)."""

    duration: float = 10.0
    dt: float = 0.01
    seed: int = 0
    initial_state: tuple[tuple[float, float, float], ...] | None = None
    initial_region: tuple[float, float, float, float] = (-2.0, 2.0, -2.0, 2.0)
    #: the random start redraws a robot closer than 2 robot_radius to another (physical robots
    #: cannot start overlapped); false: the literal independent uniform draw
    redraw_overlaps: bool = True


@dataclass(frozen=True)
class LeaderParams:
    """Leader following: robot 0 tracks P_r and ignores the formation (Sec. 4.1)."""

    enabled: bool = False


@dataclass(frozen=True)
class Obstacle:
    """A circle (``center``, ``radius``) or an axis-aligned rectangle (``min``, ``max``)."""

    type: str = "circle"
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.5
    min: tuple[float, float] = (0.0, 0.0)
    max: tuple[float, float] = (1.0, 1.0)


@dataclass(frozen=True)
class ObstacleAvoidanceParams:
    """Obstacle term of (eq. 8, 9, 11)."""

    detection_distance: float = 0.3
    angle_range: tuple[float, float] = (2.0, 2.0 * math.pi)
    mode: str = "direction"


@dataclass(frozen=True)
class Params:
    """A whole parameter set (a parameter file, or a scenario file with its extra sections)."""

    potential: PotentialParams = field(default_factory=PotentialParams)
    tracking: TrackingParams = field(default_factory=TrackingParams)
    formation: FormationParams = field(default_factory=FormationParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    leader: LeaderParams = field(default_factory=LeaderParams)
    obstacles: tuple[Obstacle, ...] = ()
    obstacle_avoidance: ObstacleAvoidanceParams = field(default_factory=ObstacleAvoidanceParams)

    def replace(self, **sections: Any) -> "Params":
        """Return a copy with whole sections, or ``section={field: value}`` updates, replaced.

        The result is validated like a file.

        Examples
        --------
        >>> Params().replace(potential={"l_r": 0.2}).potential.l_r
        0.2
        """
        data = to_dict(self)
        for name, update in sections.items():
            if name not in data:
                raise ParameterError(name, update, "is not a section of a parameter set")
            if dataclasses.is_dataclass(update):
                data[name] = to_dict_section(update)
            elif isinstance(update, dict) and isinstance(data[name], dict):
                data[name] = {**data[name], **update}
            else:
                data[name] = update
        if data["scenario"].get("initial_state") is None:
            data["scenario"].pop("initial_state", None)
        else:
            f = sections.get("formation")
            explicit = dataclasses.is_dataclass(f) or (isinstance(f, dict) and "n_robots" in f)
            if not explicit:
                data["formation"].pop("n_robots", None)  # the initial state sets it
        return from_dict(data)


DEFAULT = Params()

_SECTIONS: dict[str, type] = {
    "potential": PotentialParams,
    "tracking": TrackingParams,
    "formation": FormationParams,
    "reference": ReferenceParams,
    "scenario": ScenarioParams,
    "leader": LeaderParams,
    "obstacle_avoidance": ObstacleAvoidanceParams,
}
_ARRAY_SECTIONS: dict[str, type] = {"obstacles": Obstacle}


# ----------------------------------------------------------------------------- value rules


def _suggest(name: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _number(fq: str, v: Any, *, allow_inf: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(fq, v, "must be a number")
    x = float(v)
    if math.isnan(x):
        raise ParameterError(fq, v, "must not be NaN")
    if math.isinf(x) and not allow_inf:
        raise ParameterError(fq, v, "must be finite")
    return x


def _positive(fq: str, v: Any, *, allow_inf: bool = False) -> float:
    x = _number(fq, v, allow_inf=allow_inf)
    if not x > 0:
        raise ParameterError(fq, v, "must be > 0")
    return x


def _nonnegative(fq: str, v: Any) -> float:
    x = _number(fq, v)
    if not x >= 0:
        raise ParameterError(fq, v, "must be >= 0")
    return x


def _integer(fq: str, v: Any, minimum: int, maximum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ParameterError(fq, v, "must be an integer")
    if v < minimum:
        raise ParameterError(fq, v, f"must be >= {minimum}")
    if maximum is not None and v > maximum:
        raise ParameterError(fq, v, f"must be <= {maximum}")
    return int(v)


def _choice(fq: str, v: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(v, str) or v not in choices:
        listed = ", ".join(f'"{c}"' for c in choices)
        hint = _suggest(v, list(choices)) if isinstance(v, str) else ""
        raise ParameterError(fq, v, f"must be one of {listed}{hint}")
    return v


def _boolean(fq: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ParameterError(fq, v, "must be true or false")
    return v


def _vector(fq: str, v: Any, n: int) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ParameterError(fq, v, f"must be a list of {n} numbers")
    return tuple(_number(f"{fq}[{i}]", x) for i, x in enumerate(v))


def _vector_list(fq: str, v: Any, n: int, minimum: int) -> tuple[tuple[float, ...], ...]:
    if not isinstance(v, (list, tuple)):
        raise ParameterError(fq, v, f"must be a list of [{n} numbers] entries")
    if len(v) < minimum:
        raise ParameterError(fq, v, f"must have at least {minimum} "
                                    f"{'entry' if minimum == 1 else 'entries'}")
    return tuple(_vector(f"{fq}[{i}]", row, n) for i, row in enumerate(v))


def _point(fq: str, v: Any) -> tuple[float, float]:
    """A position: both coordinates within +-COORDINATE_BOUND, like scenario.initial_state
    (the simulator declares divergence beyond it; the analyses would be told a point at 1e300)."""
    xy = _vector(fq, v, 2)
    if max(abs(xy[0]), abs(xy[1])) > COORDINATE_BOUND:
        raise ParameterError(fq, list(v), f"x and y must lie within +-{COORDINATE_BOUND:g}")
    return xy


def _bounded(fq: str, x: float) -> float:
    if abs(x) > COORDINATE_BOUND:
        raise ParameterError(fq, x, f"must be at most {COORDINATE_BOUND:g}")
    return x


# ----------------------------------------------------------------------------- sections


def _check_keys(section: str, given: dict, cls: type) -> None:
    names = [f.name for f in dataclasses.fields(cls)]
    for key in given:
        if key not in names:
            raise ParameterError(f"{section}.{key}", given[key],
                                 f"is not a known key of [{section}]{_suggest(key, names)}")


def _potential(d: dict) -> PotentialParams:
    p = PotentialParams()
    c_a = _positive("potential.c_a", d.get("c_a", p.c_a))
    l_a = _positive("potential.l_a", d.get("l_a", p.l_a))
    c_r = _positive("potential.c_r", d.get("c_r", p.c_r))
    l_r = _positive("potential.l_r", d.get("l_r", p.l_r))
    if l_r == l_a:
        raise ParameterError("potential.l_r", d.get("l_r", p.l_r),
                             f"must differ from potential.l_a = {l_a} (the potential degenerates)")
    s_d = _positive("potential.sensing_distance", d.get("sensing_distance", p.sensing_distance),
                    allow_inf=True)
    return PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=s_d)


def _tracking(d: dict) -> TrackingParams:
    p = TrackingParams()
    return TrackingParams(
        k=_positive("tracking.k", d.get("k", p.k)),
        gamma=_positive("tracking.gamma", d.get("gamma", p.gamma)),
        feedforward=_choice("tracking.feedforward", d.get("feedforward", p.feedforward),
                            ("exact", "none")),
        v_max=_positive("tracking.v_max", d.get("v_max", p.v_max), allow_inf=True),
        w_max=_positive("tracking.w_max", d.get("w_max", p.w_max), allow_inf=True),
        sample_period=_nonnegative("tracking.sample_period",
                                   d.get("sample_period", p.sample_period)),
    )


def _formation(d: dict) -> FormationParams:
    p = FormationParams()
    return FormationParams(
        alpha1=_positive("formation.alpha1", d.get("alpha1", p.alpha1)),
        alpha2=_nonnegative("formation.alpha2", d.get("alpha2", p.alpha2)),
        n_robots=_integer("formation.n_robots", d.get("n_robots", p.n_robots), 1,
                          MAX_ROBOTS),
        robot_radius=_nonnegative("formation.robot_radius",
                                  d.get("robot_radius", p.robot_radius)),
    )


def _reference(d: dict) -> ReferenceParams:
    p = ReferenceParams()
    points = _vector_list("reference.points", d.get("points", p.points), 2, 1)
    return ReferenceParams(
        max_speed=_nonnegative("reference.max_speed", d.get("max_speed", p.max_speed)),
        type=_choice("reference.type", d.get("type", p.type),
                     ("static", "line", "circle", "chirp", "waypoints")),
        position=_point("reference.position", d.get("position", p.position)),
        velocity=_vector("reference.velocity", d.get("velocity", p.velocity), 2),
        center=_point("reference.center", d.get("center", p.center)),
        radius=_bounded("reference.radius", _positive("reference.radius",
                                                      d.get("radius", p.radius))),
        omega=_number("reference.omega", d.get("omega", p.omega)),
        points=tuple(_point(f"reference.points[{i}]", row) for i, row in enumerate(points)),
        speed=_positive("reference.speed", d.get("speed", p.speed)),
    )


def _scenario(d: dict) -> ScenarioParams:
    p = ScenarioParams()
    duration = _positive("scenario.duration", d.get("duration", p.duration))
    dt = _positive("scenario.dt", d.get("dt", p.dt))
    if dt > duration:
        raise ParameterError("scenario.dt", dt, f"must be <= scenario.duration = {duration}")
    if duration / dt > MAX_STEPS:
        raise ParameterError("scenario.duration", duration,
                             f"must be at most {MAX_STEPS:.0e} steps of scenario.dt = {dt} "
                             f"(got {duration / dt:.3g} steps)")
    seed = _integer("scenario.seed", d.get("seed", p.seed), 0)
    initial_state = None
    if "initial_state" in d:
        initial_state = _vector_list("scenario.initial_state", d["initial_state"], 3, 1)
        for i, row in enumerate(initial_state):
            if max(abs(row[0]), abs(row[1])) > COORDINATE_BOUND:
                raise ParameterError(f"scenario.initial_state[{i}]", list(row),
                                     f"x and y must lie within +-{COORDINATE_BOUND:g}")
    region = _vector("scenario.initial_region", d.get("initial_region", p.initial_region), 4)
    if max(abs(x) for x in region) > COORDINATE_BOUND:
        raise ParameterError("scenario.initial_region", list(region),
                             f"must lie within +-{COORDINATE_BOUND:g}")
    if not (region[0] < region[1] and region[2] < region[3]):
        raise ParameterError("scenario.initial_region", d.get("initial_region"),
                             "must be [xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax")
    redraw = _boolean("scenario.redraw_overlaps", d.get("redraw_overlaps", p.redraw_overlaps))
    return ScenarioParams(duration=duration, dt=dt, seed=seed, initial_state=initial_state,
                          initial_region=region, redraw_overlaps=redraw)


def _leader(d: dict) -> LeaderParams:
    return LeaderParams(enabled=_boolean("leader.enabled", d.get("enabled", False)))


def _obstacle(i: int, d: dict) -> Obstacle:
    fq = f"obstacles[{i}]"
    if not isinstance(d, dict):
        raise ParameterError(fq, d, "must be a table ([[obstacles]])")
    _check_keys(fq, d, Obstacle)
    kind = _choice(f"{fq}.type", d.get("type", "circle"), ("circle", "rectangle"))
    if kind == "circle":
        for key in ("min", "max"):
            if key in d:
                raise ParameterError(f"{fq}.{key}", d[key], 'is not used by type = "circle"')
        for key in ("center", "radius"):
            if key not in d:
                raise ParameterError(f"{fq}.{key}", None, 'is required for type = "circle"')
        return Obstacle(type="circle", center=_vector(f"{fq}.center", d["center"], 2),
                        radius=_positive(f"{fq}.radius", d["radius"]))
    for key in ("center", "radius"):
        if key in d:
            raise ParameterError(f"{fq}.{key}", d[key], 'is not used by type = "rectangle"')
    for key in ("min", "max"):
        if key not in d:
            raise ParameterError(f"{fq}.{key}", None, 'is required for type = "rectangle"')
    lo = _vector(f"{fq}.min", d["min"], 2)
    hi = _vector(f"{fq}.max", d["max"], 2)
    if not (lo[0] < hi[0] and lo[1] < hi[1]):
        raise ParameterError(f"{fq}.max", d["max"], f"must exceed {fq}.min = {list(lo)} in both coordinates")
    return Obstacle(type="rectangle", min=lo, max=hi)


def _obstacle_avoidance(d: dict) -> ObstacleAvoidanceParams:
    p = ObstacleAvoidanceParams()
    lo, hi = _vector("obstacle_avoidance.angle_range", d.get("angle_range", p.angle_range), 2)
    if lo > hi:
        raise ParameterError("obstacle_avoidance.angle_range", d.get("angle_range"),
                             "must be [low, high] with low <= high")
    return ObstacleAvoidanceParams(
        detection_distance=_nonnegative("obstacle_avoidance.detection_distance",
                                        d.get("detection_distance", p.detection_distance)),
        angle_range=(lo, hi),
        mode=_choice("obstacle_avoidance.mode", d.get("mode", p.mode), ("direction", "literal")),
    )


_BUILDERS = {
    "potential": _potential,
    "tracking": _tracking,
    "formation": _formation,
    "reference": _reference,
    "scenario": _scenario,
    "leader": _leader,
    "obstacle_avoidance": _obstacle_avoidance,
}


def from_dict(data: dict) -> Params:
    """Validate a nested mapping (as parsed from TOML) and build :class:`Params`.

    Parameters
    ----------
    data : dict
        ``{section: {field: value}}``; sections and fields left out keep their defaults,
        ``obstacles`` is a list of tables.

    Returns
    -------
    Params
        Frozen and validated; ``from_dict(to_dict(p)) == p``.

    Raises
    ------
    ParameterError
        On the first field that breaks its rule (docs/interface.md s. 1): unknown section or key,
        wrong type, NaN, a value outside its range, ``l_r == l_a``, or an ``initial_state``
        whose length contradicts an explicit ``formation.n_robots``.
    InputError
        ``data`` is not a mapping.

    Examples
    --------
    >>> from_dict({"potential": {"l_r": 0.2}}).potential.l_r
    0.2
    >>> from_dict({"potential": {"l_r": 1.0}})
    Traceback (most recent call last):
        ...
    cno_analysis.errors.ParameterError: potential.l_r: must differ from potential.l_a = 1.0 (the potential degenerates), got 1.0
    """
    if not isinstance(data, dict):
        raise InputError(f"a parameter set must be a table, got {type(data).__name__}")
    known = list(_SECTIONS) + list(_ARRAY_SECTIONS)
    for name, value in data.items():
        if name not in known:
            raise ParameterError(name, value, f"is not a known section{_suggest(name, known)}")
        if name in _SECTIONS:
            if not isinstance(value, dict):
                raise ParameterError(name, value, f"must be a table ([{name}])")
            _check_keys(name, value, _SECTIONS[name])
    sections = {name: _BUILDERS[name](data.get(name, {})) for name in _SECTIONS}
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ParameterError("obstacles", raw_obstacles, "must be an array of tables ([[obstacles]])")
    obstacles = tuple(_obstacle(i, o) for i, o in enumerate(raw_obstacles))

    scenario: ScenarioParams = sections["scenario"]
    formation: FormationParams = sections["formation"]
    if scenario.initial_state is not None:
        n = len(scenario.initial_state)
        given = data.get("formation", {}).get("n_robots")
        if given is not None and given != n:
            raise ParameterError("formation.n_robots", given,
                                 f"must equal the {n} rows of scenario.initial_state when both are given")
        sections["formation"] = dataclasses.replace(formation, n_robots=n)
    return Params(obstacles=obstacles, **sections)


def hold_steps(params: Params) -> int:
    """Steps of ``scenario.dt`` per sample of ``tracking.sample_period`` (0: continuous control).

    The rule of every command that simulates the scenario (``simulate``, ``check``, ``report``):
    the zero-order hold lasts whole steps, so a positive period must be a whole multiple of dt.
    The analyses of the sampled loop alone accept any period.

    Raises
    ------
    ParameterError
        ``tracking.sample_period`` is positive and not a whole multiple of ``scenario.dt``.
    """
    period, dt = params.tracking.sample_period, params.scenario.dt
    if period == 0:
        return 0
    hold = int(round(period / dt))
    if hold < 1 or abs(hold * dt - period) > 1e-9 * period:
        raise ParameterError("tracking.sample_period", period,
                             f"must be 0 or a positive whole multiple of scenario.dt = {dt:g} "
                             "when the scenario is simulated (the commands are held over whole "
                             "steps)")
    return hold


def parse_toml(text: str, source: str) -> dict:
    """``tomllib.loads`` with its failures as one-line :class:`InputError` quoting ``source``
    (shared by parameter files and sweep SPECs)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: malformed TOML: {exc}") from None
    except RecursionError:   # tomllib parses nested arrays / inline tables recursively
        raise InputError(f"{source}: malformed TOML: arrays or inline tables nested too deeply "
                         "to parse (no field nests more than 2 levels)") from None


def loads(text: str, source: str = "<string>") -> Params:
    """Parse TOML text into validated :class:`Params`.

    Parameters
    ----------
    text : str
        A parameter file's contents; sections and fields left out keep their defaults
        (:data:`DEFAULT`, the paper's Fig. 5 set).
    source : str
        Name quoted in the messages of malformed TOML.

    Returns
    -------
    Params

    Raises
    ------
    InputError
        Malformed TOML (the message quotes ``source`` and the parser's location).
    ParameterError
        A field breaks its rule.

    Examples
    --------
    >>> loads("[potential]\\nc_r = 2.0\\n").potential.c_r
    2.0
    >>> loads("[potential\\n", source="x.toml")          # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    cno_analysis.errors.InputError: x.toml: malformed TOML: ...
    """
    data = parse_toml(text, source)
    try:
        return from_dict(data)
    except RecursionError:
        raise InputError(f"{source}: a value is nested too deeply (no parameter nests more "
                         "than 2 levels)") from None


def load(path: str | Path | None) -> Params:
    """Read a parameter or scenario file; ``None`` gives the embedded default (Fig. 5).

    Parameters
    ----------
    path : str, Path or None
        A TOML file (docs/interface.md s. 1), read as UTF-8 (a leading BOM is ignored).

    Returns
    -------
    Params

    Raises
    ------
    InputError
        The file is missing, unreadable, not UTF-8 or not TOML.
    ParameterError
        A field breaks its rule.

    Examples
    --------
    >>> load(None) is DEFAULT
    True
    >>> load("no/such/file.toml")
    Traceback (most recent call last):
        ...
    cno_analysis.errors.InputError: no/such/file.toml: no such file
    """
    if path is None:
        return DEFAULT
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")   # a leading BOM is not TOML's business
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a directory, expected a TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read: {exc}") from None
    return loads(text, source=str(p))


# ----------------------------------------------------------------------------- output


def to_dict_section(obj: Any) -> Any:
    """Plain (JSON/TOML-friendly) form of a section dataclass, tuples as lists."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict_section(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict_section(x) for x in obj]
    return obj


def to_dict(params: Params) -> dict:
    """The parameter set as a nested dict; ``from_dict(to_dict(p)) == p``.

    Parameters
    ----------
    params : Params

    Returns
    -------
    dict
        ``{section: {field: value}}`` with tuples as lists, ``obstacles`` a list of tables.

    Raises
    ------
    ParameterError
        ``params`` is not a :class:`Params`.

    Examples
    --------
    >>> d = to_dict(DEFAULT)
    >>> d["potential"]["l_r"], from_dict(d) == DEFAULT
    (0.1, True)
    """
    params = require_params(params)
    out = {name: to_dict_section(getattr(params, name)) for name in _SECTIONS}
    if out["scenario"]["initial_state"] is None:
        del out["scenario"]["initial_state"]
    out["obstacles"] = [
        {k: v for k, v in to_dict_section(o).items()
         if k in (("type", "center", "radius") if o.type == "circle" else ("type", "min", "max"))}
        for o in params.obstacles
    ]
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(params: Params) -> str:
    """The parameter set as TOML text that :func:`loads` reads back unchanged.

    Parameters
    ----------
    params : Params

    Returns
    -------
    str
        Every section with every field (infinities as ``inf``).

    Raises
    ------
    ParameterError
        ``params`` is not a :class:`Params`.

    Examples
    --------
    >>> text = to_toml(DEFAULT)
    >>> text.splitlines()[:3]
    ['[potential]', 'c_a = 1.0', 'l_a = 1.0']
    >>> loads(text) == DEFAULT
    True
    """
    data = to_dict(params)
    lines: list[str] = []
    for name in _SECTIONS:
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in data[name].items())
        lines.append("")
    for obstacle in data["obstacles"]:
        lines.append("[[obstacles]]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in obstacle.items())
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- arguments
#
# The argument convention of the Python API (docs/api.md, "Conventions"): a function that
# analyses the whole controller takes the whole set as ``params``; a function that needs one
# section takes that section under the section's name (``potential``, ``tracking``, ...).
# Passing the other one is refused with the argument named, rather than failing later with an
# AttributeError deep inside.


def require_params(value: Any, name: str = "params") -> Params:
    """``value`` if it is a whole :class:`Params`, else a :class:`ParameterError` naming ``name``.

    Parameters
    ----------
    value : Params
        What the caller passed.
    name : str
        The argument's name, quoted in the message.

    Returns
    -------
    Params
        ``value`` itself.

    Raises
    ------
    ParameterError
        ``value`` is a section or anything else but a :class:`Params`.

    Examples
    --------
    >>> require_params(DEFAULT) is DEFAULT
    True
    >>> require_params(DEFAULT.potential)
    Traceback (most recent call last):
        ...
    cno_analysis.errors.ParameterError: params: must be a whole parameter set (a Params: cno_analysis.params.load(path) or DEFAULT), not a section, got 'PotentialParams'
    """
    if isinstance(value, Params):
        return value
    what = "not a section" if type(value) in _SECTIONS.values() else "not a parameter section"
    raise ParameterError(name, type(value).__name__, "must be a whole parameter set (a Params: "
                         f"cno_analysis.params.load(path) or DEFAULT), {what}")


def require_section(value: Any, section: str) -> Any:
    """``value`` if it is the ``[section]`` dataclass, else a :class:`ParameterError` naming it.

    Parameters
    ----------
    value : PotentialParams, TrackingParams, ...
        What the caller passed as the argument named ``section``.
    section : str
        A section name: ``potential``, ``tracking``, ``formation``, ``reference``,
        ``scenario``, ``leader`` or ``obstacle_avoidance``.

    Returns
    -------
    the section dataclass
        ``value`` itself.

    Raises
    ------
    ParameterError
        ``value`` is a whole :class:`Params` (the message says which attribute to pass) or
        anything else.

    Examples
    --------
    >>> require_section(DEFAULT.potential, "potential").l_r
    0.1
    >>> require_section(DEFAULT, "potential")
    Traceback (most recent call last):
        ...
    cno_analysis.errors.ParameterError: potential: must be the [potential] section (a PotentialParams), e.g. params.potential, not a whole Params, got 'Params'
    """
    cls = _SECTIONS[section]
    if isinstance(value, cls):
        return value
    whole = ", not a whole Params" if isinstance(value, Params) else ""
    raise ParameterError(section, type(value).__name__, f"must be the [{section}] section "
                         f"(a {cls.__name__}), e.g. params.{section}{whole}")
