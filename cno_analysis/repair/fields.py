"""Which parameter fields ``repair`` may change, how they are named, and the distance it minimises.

A field is named by its dotted TOML path (``potential.c_r``); a bare key (``c_r``) is accepted
when exactly one repairable field has it. Only the positive real fields that the repair
constraints model can be free (:data:`REPAIRABLE`); ``--fix`` may name any field of a parameter
set. Every refusal is a :class:`~cno_analysis.errors.ParameterError` naming the option, the value
and the rule, which the CLI prints as one line with exit code 2.

The distance between the original set p0 and a candidate p is (README, "repair")::

    D(p0, p) = sum over the free fields f of  w_f (ln p_f - ln p0_f)^2,

a sum of squared log-ratios: scale-free (halving and doubling cost the same) and zero only at
p0. Fixed fields do not move, so they contribute nothing.
"""

from __future__ import annotations

import difflib
import math
from typing import Iterable, Mapping

from ..errors import ParameterError
from ..params import Params, to_dict

__all__ = ["REPAIRABLE", "DEFAULT_FREE", "field_value", "all_fields", "parse_fields",
           "resolve_free", "check_weights", "log_distance", "with_values"]

#: The positive real fields the repair constraints model, with what they enter.
REPAIRABLE: dict[str, str] = {
    "potential.c_a": "attraction strength (eq. 6-7)",
    "potential.l_a": "attraction length (eq. 6-7)",
    "potential.c_r": "repulsion strength (eq. 6-7)",
    "potential.l_r": "repulsion length (eq. 6-7)",
    "potential.sensing_distance": "sensing cut-off s_d (finite values only)",
    "formation.alpha1": "formation gain (eq. 10)",
    "tracking.k": "heading gain (eq. 4)",
    "tracking.gamma": "speed gain (eq. 4)",
    "formation.robot_radius": "robot radius (safe separation 2 robot_radius)",
    "reference.max_speed": "reference speed bound W (eq. 5)",
    "scenario.dt": "integration step (RK4 stability limits)",
    "scenario.initial_region": "spread of the random start: a scale about the region's centre",
}

#: Fields whose repaired "value" is a scale factor of the original (1 = unchanged).
SCALE_FIELDS = ("scenario.initial_region",)

#: Free by default (issue 15: the potential, alpha1, k, gamma; never n_robots, robot_radius,
#: max_speed or the scenario unless named).
DEFAULT_FREE: tuple[str, ...] = ("potential.c_a", "potential.l_a", "potential.c_r",
                                 "potential.l_r", "potential.sensing_distance",
                                 "formation.alpha1", "tracking.k", "tracking.gamma")


def all_fields(params: Params) -> list[str]:
    """Every dotted field of a parameter set's sections (obstacles excluded)."""
    data = to_dict(params)
    return [f"{section}.{key}" for section, table in data.items() if isinstance(table, dict)
            for key in table] + ["scenario.initial_state"]


def field_value(params: Params, dotted: str):
    """The value of ``section.key`` in ``params`` (1.0, the unit scale, for
    :data:`SCALE_FIELDS`)."""
    if dotted in SCALE_FIELDS:
        return 1.0
    section, key = dotted.split(".", 1)
    return getattr(getattr(params, section), key)


def with_values(params: Params, values: Mapping[str, float]) -> Params:
    """A validated copy of ``params`` with the dotted fields set to ``values``."""
    sections: dict[str, dict] = {}
    for dotted, v in values.items():
        section, key = dotted.split(".", 1)
        if dotted == "scenario.initial_region":
            x0, x1, y0, y1 = params.scenario.initial_region
            cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
            v = [cx - v * hx, cx + v * hx, cy - v * hy, cy + v * hy]
            sections.setdefault(section, {})[key] = [float(x) for x in v]
            continue
        sections.setdefault(section, {})[key] = float(v)
    return params.replace(**sections) if sections else params


def _resolve_one(name: str, option: str, known: list[str], rule: str) -> str:
    if name in known:
        return name
    if "." not in name:
        matches = [k for k in known if k.split(".", 1)[1] == name]
        if len(matches) == 1:
            return matches[0]
        if len(matches) > 1:
            raise ParameterError(option, name, f"is ambiguous: write one of {', '.join(matches)}")
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise ParameterError(option, name, f"{rule}{hint}")


def parse_fields(spec: str | Iterable[str] | None, option: str, known: Iterable[str],
                 rule: str) -> list[str]:
    """Split a comma-separated FIELDS list (or take a list) and resolve every name in ``known``.

    Raises
    ------
    ParameterError
        ``option`` names the option, the value the offending name, e.g.
        ``--free: must name a field repair can change (...), got 'potential.cr'``.
    """
    if spec is None:
        return []
    names = spec.split(",") if isinstance(spec, str) else list(spec)
    known = list(known)
    out: list[str] = []
    for raw in names:
        if not isinstance(raw, str):
            raise ParameterError(option, raw, "must be dotted field names (strings)")
        name = raw.strip()
        section = [k for k in known if k.split(".", 1)[0] == name]
        if section and option == "--free":   # a section name stands for its fields
            out.extend(k for k in section if k not in out)
            continue
        if not name:
            raise ParameterError(option, spec if isinstance(spec, str) else names,
                                 "must be a comma-separated list of dotted fields, "
                                 "with no empty entry")
        resolved = _resolve_one(name, option, known, rule)
        if resolved not in out:
            out.append(resolved)
    return out


def resolve_free(params: Params, free=None, fix=None) -> list[str]:
    """The free fields: ``free`` (default :data:`DEFAULT_FREE`) minus ``fix``.

    An infinite ``sensing_distance`` in the default set is left fixed (it cannot move by a
    finite log-ratio and satisfies r* < s_d already); naming it explicitly is refused.

    Raises
    ------
    ParameterError
        An unknown or non-repairable field, a field both free and fixed, an empty result, or a
        named ``sensing_distance`` that is infinite.
    """
    repairable_rule = ("must name a field repair can change (" + ", ".join(REPAIRABLE) + ")")
    explicit = free is not None
    names = (parse_fields(free, "--free", REPAIRABLE, repairable_rule) if explicit
             else list(DEFAULT_FREE))
    if "scenario.initial_region" in names and params.scenario.initial_state is not None:
        raise ParameterError("--free", "scenario.initial_region", "cannot be free: "
                             "scenario.initial_state is given, so the region is not used")
    for name in names:
        v = field_value(params, name)
        if math.isfinite(v) and not v > 0:
            raise ParameterError("--free", name, f"cannot be free at {v!r} (the distance is a "
                                                 "log-ratio; give a positive value first)")
    fixed = parse_fields(fix, "--fix", all_fields(params), "must name a field of a parameter set")
    if explicit:
        # a field named on its own in both lists is a contradiction; a section in --free
        # minus a field in --fix is not
        sections = {k.split(".", 1)[0] for k in REPAIRABLE}
        raw = free.split(",") if isinstance(free, str) else list(free)
        singled = parse_fields([n for n in raw if n.strip() not in sections], "--free",
                               REPAIRABLE, repairable_rule)
        both = [n for n in singled if n in fixed]
        if both:
            raise ParameterError("--fix", both[0], "is also listed in --free; a field is free "
                                                   "or fixed, not both")
    names = [n for n in names if n not in fixed]
    s_d = "potential.sensing_distance"
    if s_d in names and not math.isfinite(params.potential.sensing_distance):
        if explicit:
            raise ParameterError("--free", s_d, "cannot be free while it is inf (no finite "
                                                "log-ratio); give a finite value first")
        names.remove(s_d)
    if not names:
        raise ParameterError("--free", free if explicit else ",".join(DEFAULT_FREE),
                             "leaves no field free once --fix is applied")
    return names


def check_weights(weights, free: list[str]) -> dict[str, float]:
    """Weights of the distance: one positive finite number per free field (default 1).

    Raises
    ------
    ParameterError
        A weight for a field that is not free, or one that is not a positive finite number.
    """
    out = {f: 1.0 for f in free}
    for name, w in (weights or {}).items():
        if name not in out:
            raise ParameterError("weights", name, f"must name a free field ({', '.join(free)})")
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w)
                                                                          and w > 0):
            raise ParameterError(f"weights.{name}", w, "must be a finite number > 0")
        out[name] = float(w)
    return out


def log_distance(original: Params, candidate: Params, weights: Mapping[str, float]) -> float:
    """D = sum_f w_f ln(candidate_f / original_f)^2 over the fields of ``weights``.

    Parameters
    ----------
    original, candidate : Params
        Whole parameter sets.
    weights : mapping of str to float
        Dotted field (``potential.c_r``) -> weight; ``scenario.initial_region`` counts its
        width.

    Returns
    -------
    float
        >= 0; 0 when no weighted field changed. Scale-free: doubling or halving a field
        costs the same, ln(2)^2.

    Raises
    ------
    AttributeError
        A field of ``weights`` that is not a field of a parameter set (the public entry,
        :func:`~cno_analysis.repair.repair`, validates ``weights`` first with a field-named
        :class:`~cno_analysis.errors.ParameterError`).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> q = DEFAULT.replace(potential={"c_r": 2.0})
    >>> round(log_distance(DEFAULT, q, {"potential.c_r": 1.0}), 6)   # ln(2)^2
    0.480453
    """
    total = 0.0
    for name, w in weights.items():
        if name == "scenario.initial_region":
            a = original.scenario.initial_region[1] - original.scenario.initial_region[0]
            b = candidate.scenario.initial_region[1] - candidate.scenario.initial_region[0]
        else:
            a, b = float(field_value(original, name)), float(field_value(candidate, name))
        if a == b:
            continue
        total += w * math.log(b / a) ** 2
    return total
