"""The whole parameter set: :class:`Params`, its validation from a mapping and back, and the
refusal of a section where the whole set is expected (docs/interface.md s. 1)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ..errors import InputError, ParameterError
from .build import BUILDERS, build_obstacle
from .rules import check_keys, suggest
from .sections import (ARRAY_SECTIONS, SECTIONS, FormationParams, LeaderParams, Obstacle,
                       ObstacleAvoidanceParams, PotentialParams, ReferenceParams, SafetyParams,
                       ScenarioParams, TrackingParams, to_dict_section)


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
    safety: SafetyParams = field(default_factory=SafetyParams)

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
    known = list(SECTIONS) + list(ARRAY_SECTIONS)
    for name, value in data.items():
        if name not in known:
            raise ParameterError(name, value, f"is not a known section{suggest(name, known)}")
        if name in SECTIONS:
            if not isinstance(value, dict):
                raise ParameterError(name, value, f"must be a table ([{name}])")
            check_keys(name, value, SECTIONS[name])
    sections = {name: BUILDERS[name](data.get(name, {})) for name in SECTIONS}
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ParameterError("obstacles", raw_obstacles, "must be an array of tables ([[obstacles]])")
    obstacles = tuple(build_obstacle(i, o) for i, o in enumerate(raw_obstacles))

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
    out = {name: to_dict_section(getattr(params, name)) for name in SECTIONS}
    if out["scenario"]["initial_state"] is None:
        del out["scenario"]["initial_state"]
    out["obstacles"] = [
        {k: v for k, v in to_dict_section(o).items()
         if k in (("type", "center", "radius") if o.type == "circle" else ("type", "min", "max"))}
        for o in params.obstacles
    ]
    return out


# Refused by name at the entry, not as an AttributeError deep inside (docs/api.md, "Conventions").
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
    what = "not a section" if type(value) in SECTIONS.values() else "not a parameter section"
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
    cls = SECTIONS[section]
    if isinstance(value, cls):
        return value
    whole = ", not a whole Params" if isinstance(value, Params) else ""
    raise ParameterError(section, type(value).__name__, f"must be the [{section}] section "
                         f"(a {cls.__name__}), e.g. params.{section}{whole}")
