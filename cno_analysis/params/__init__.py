"""Parameter sets: frozen dataclasses, TOML in and out, and all validation (docs/interface.md s. 1).

No numerics live here. Every rule of docs/interface.md s. 1 is enforced in one place, :func:`from_dict`,
which raises :class:`~cno_analysis.errors.ParameterError` naming the field, the value and the
rule. The default :class:`Params` is the paper's flocking set (Fig. 5: l_a = 1, c_a = 1,
l_r = 1/10, c_r = 1) with our choices for what the paper leaves open (README, "Parameters the
paper does not give").

The modules: :mod:`.sections` (the section dataclasses and bounds), :mod:`.rules` (the value
rules), :mod:`.build` (one builder per section), :mod:`.paramset` (the whole :class:`Params`,
``from_dict``/``to_dict`` and the argument checks), :mod:`.tomlio` (TOML in and out).
"""

from __future__ import annotations

from .paramset import (DEFAULT, Params, from_dict, hold_steps, require_params, require_section,
                       to_dict)
from .sections import (COORDINATE_BOUND, INF, MAX_ROBOTS, MAX_STEPS, FormationParams,
                       LeaderParams, Obstacle, ObstacleAvoidanceParams, PotentialParams,
                       ReferenceParams, SafetyParams, ScenarioParams, TrackingParams,
                       to_dict_section)
from .tomlio import load, loads, parse_toml, to_toml

# hold_steps, parse_toml, to_dict_section and INF serve the toolkit's own layers, not users.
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
    "SafetyParams",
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
