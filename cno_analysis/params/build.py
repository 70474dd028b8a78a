"""One builder per section: a ``[section]`` table validated into its dataclass
(docs/interface.md s. 1)."""

from __future__ import annotations

from ..errors import ParameterError
from .rules import (boolean, bounded, check_keys, choice, integer, nonnegative, number, point,
                    positive, vector, vector_list)
from .sections import (COORDINATE_BOUND, MAX_ROBOTS, MAX_SAFETY_RUNS, MAX_STEPS,
                       FormationParams, LeaderParams, Obstacle, ObstacleAvoidanceParams,
                       PotentialParams, ReferenceParams, SafetyParams, ScenarioParams,
                       TrackingParams)


def build_potential(d: dict) -> PotentialParams:
    p = PotentialParams()
    c_a = positive("potential.c_a", d.get("c_a", p.c_a))
    l_a = positive("potential.l_a", d.get("l_a", p.l_a))
    c_r = positive("potential.c_r", d.get("c_r", p.c_r))
    l_r = positive("potential.l_r", d.get("l_r", p.l_r))
    if l_r == l_a:
        raise ParameterError("potential.l_r", d.get("l_r", p.l_r),
                             f"must differ from potential.l_a = {l_a} (the potential degenerates)")
    s_d = positive("potential.sensing_distance", d.get("sensing_distance", p.sensing_distance),
                    allow_inf=True)
    return PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=s_d)


def build_tracking(d: dict) -> TrackingParams:
    p = TrackingParams()
    return TrackingParams(
        k=positive("tracking.k", d.get("k", p.k)),
        gamma=positive("tracking.gamma", d.get("gamma", p.gamma)),
        feedforward=choice("tracking.feedforward", d.get("feedforward", p.feedforward),
                            ("exact", "none")),
        v_max=positive("tracking.v_max", d.get("v_max", p.v_max), allow_inf=True),
        w_max=positive("tracking.w_max", d.get("w_max", p.w_max), allow_inf=True),
        sample_period=nonnegative("tracking.sample_period",
                                   d.get("sample_period", p.sample_period)),
    )


def build_formation(d: dict) -> FormationParams:
    p = FormationParams()
    return FormationParams(
        alpha1=positive("formation.alpha1", d.get("alpha1", p.alpha1)),
        alpha2=nonnegative("formation.alpha2", d.get("alpha2", p.alpha2)),
        n_robots=integer("formation.n_robots", d.get("n_robots", p.n_robots), 1,
                          MAX_ROBOTS),
        robot_radius=nonnegative("formation.robot_radius",
                                  d.get("robot_radius", p.robot_radius)),
    )


def build_reference(d: dict) -> ReferenceParams:
    p = ReferenceParams()
    points = vector_list("reference.points", d.get("points", p.points), 2, 1)
    return ReferenceParams(
        max_speed=nonnegative("reference.max_speed", d.get("max_speed", p.max_speed)),
        type=choice("reference.type", d.get("type", p.type),
                     ("static", "line", "circle", "chirp", "waypoints")),
        position=point("reference.position", d.get("position", p.position)),
        velocity=vector("reference.velocity", d.get("velocity", p.velocity), 2),
        center=point("reference.center", d.get("center", p.center)),
        radius=bounded("reference.radius", positive("reference.radius",
                                                      d.get("radius", p.radius))),
        omega=number("reference.omega", d.get("omega", p.omega)),
        points=tuple(point(f"reference.points[{i}]", row) for i, row in enumerate(points)),
        speed=positive("reference.speed", d.get("speed", p.speed)),
    )


def build_scenario(d: dict) -> ScenarioParams:
    p = ScenarioParams()
    duration = positive("scenario.duration", d.get("duration", p.duration))
    dt = positive("scenario.dt", d.get("dt", p.dt))
    if dt > duration:
        raise ParameterError("scenario.dt", dt, f"must be <= scenario.duration = {duration}")
    if duration / dt > MAX_STEPS:
        raise ParameterError("scenario.duration", duration,
                             f"must be at most {MAX_STEPS:.0e} steps of scenario.dt = {dt} "
                             f"(got {duration / dt:.3g} steps)")
    seed = integer("scenario.seed", d.get("seed", p.seed), 0)
    initial_state = None
    if "initial_state" in d:
        initial_state = vector_list("scenario.initial_state", d["initial_state"], 3, 1)
        for i, row in enumerate(initial_state):
            if max(abs(row[0]), abs(row[1])) > COORDINATE_BOUND:
                raise ParameterError(f"scenario.initial_state[{i}]", list(row),
                                     f"x and y must lie within +-{COORDINATE_BOUND:g}")
    region = vector("scenario.initial_region", d.get("initial_region", p.initial_region), 4)
    if max(abs(x) for x in region) > COORDINATE_BOUND:
        raise ParameterError("scenario.initial_region", list(region),
                             f"must lie within +-{COORDINATE_BOUND:g}")
    if not (region[0] < region[1] and region[2] < region[3]):
        raise ParameterError("scenario.initial_region", d.get("initial_region"),
                             "must be [xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax")
    redraw = boolean("scenario.redraw_overlaps", d.get("redraw_overlaps", p.redraw_overlaps))
    return ScenarioParams(duration=duration, dt=dt, seed=seed, initial_state=initial_state,
                          initial_region=region, redraw_overlaps=redraw)


def build_leader(d: dict) -> LeaderParams:
    return LeaderParams(enabled=boolean("leader.enabled", d.get("enabled", False)))


def build_obstacle(i: int, d: dict) -> Obstacle:
    fq = f"obstacles[{i}]"
    if not isinstance(d, dict):
        raise ParameterError(fq, d, "must be a table ([[obstacles]])")
    check_keys(fq, d, Obstacle)
    kind = choice(f"{fq}.type", d.get("type", "circle"), ("circle", "rectangle"))
    if kind == "circle":
        for key in ("min", "max"):
            if key in d:
                raise ParameterError(f"{fq}.{key}", d[key], 'is not used by type = "circle"')
        for key in ("center", "radius"):
            if key not in d:
                raise ParameterError(f"{fq}.{key}", None, 'is required for type = "circle"')
        return Obstacle(type="circle", center=vector(f"{fq}.center", d["center"], 2),
                        radius=positive(f"{fq}.radius", d["radius"]))
    for key in ("center", "radius"):
        if key in d:
            raise ParameterError(f"{fq}.{key}", d[key], 'is not used by type = "rectangle"')
    for key in ("min", "max"):
        if key not in d:
            raise ParameterError(f"{fq}.{key}", None, 'is required for type = "rectangle"')
    lo = vector(f"{fq}.min", d["min"], 2)
    hi = vector(f"{fq}.max", d["max"], 2)
    if not (lo[0] < hi[0] and lo[1] < hi[1]):
        raise ParameterError(f"{fq}.max", d["max"], f"must exceed {fq}.min = {list(lo)} in both coordinates")
    return Obstacle(type="rectangle", min=lo, max=hi)


def build_obstacle_avoidance(d: dict) -> ObstacleAvoidanceParams:
    p = ObstacleAvoidanceParams()
    lo, hi = vector("obstacle_avoidance.angle_range", d.get("angle_range", p.angle_range), 2)
    if lo > hi:
        raise ParameterError("obstacle_avoidance.angle_range", d.get("angle_range"),
                             "must be [low, high] with low <= high")
    return ObstacleAvoidanceParams(
        detection_distance=nonnegative("obstacle_avoidance.detection_distance",
                                        d.get("detection_distance", p.detection_distance)),
        angle_range=(lo, hi),
        mode=choice("obstacle_avoidance.mode", d.get("mode", p.mode), ("direction", "literal")),
    )


def build_safety(d: dict) -> SafetyParams:
    p = SafetyParams()
    runs = integer("safety.runs", d.get("runs", p.runs), 1, MAX_SAFETY_RUNS)
    first = integer("safety.first_look", d.get("first_look", p.first_look), 1)
    if first > runs:
        raise ParameterError("safety.first_look", first, f"must be <= safety.runs = {runs}")
    conf = number("safety.confidence", d.get("confidence", p.confidence))
    if not 0.5 <= conf < 1.0:
        raise ParameterError("safety.confidence", conf, "must be in [0.5, 1)")
    pmax = number("safety.max_collision_probability",
                  d.get("max_collision_probability", p.max_collision_probability))
    if not 0.0 < pmax < 1.0:
        raise ParameterError("safety.max_collision_probability", pmax, "must be in (0, 1)")
    return SafetyParams(runs=runs, first_look=first, confidence=conf,
                        max_collision_probability=pmax)


BUILDERS = {
    "potential": build_potential,
    "tracking": build_tracking,
    "formation": build_formation,
    "reference": build_reference,
    "scenario": build_scenario,
    "leader": build_leader,
    "obstacle_avoidance": build_obstacle_avoidance,
    "safety": build_safety,
}
