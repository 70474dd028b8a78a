"""The points of a sweep: a grid (the product of the axes) or quasi-random samples.

Each point is the dict of swept fields and values that override the base parameter set, and
its key: a hash of the whole parameter set it stands for, the analyses and the code version, so
``--resume`` recognises a stored row exactly when it would be computed the same way again.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

from .. import params as params_mod
from ..errors import ParameterError
from .spec import SweepSpec, sweepable_fields

__all__ = ["Point", "generate_points", "code_version", "point_key", "point_params_dict"]


@dataclass(frozen=True)
class Point:
    """One point: its index in the sweep, the swept values and its resume key."""

    index: int
    values: dict
    key: str


@functools.cache
def code_version() -> str:
    """Package version and a hash of every source file of ``cno_analysis`` (Python, and the C
    of the simulator's driver, which the compiled kernels are built from).

    Any change to the code that computes a row changes this, so ``--resume`` never reuses a row
    computed by other code (a worker whose version differs is refused, see ``runner``).
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("cno-analysis")
    except PackageNotFoundError:   # run from a source tree that is not installed
        ver = "unknown"
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for path in sorted([*root.rglob("*.py"), *root.rglob("*.c")]):
        if path.relative_to(root).as_posix() == "sweep/figures.py":
            continue   # draws rows, never computes them
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return f"{ver}+{h.hexdigest()[:16]}"


def _copy_plain(x):
    """A deep copy of plain data (dicts, lists and scalars), much faster than copy.deepcopy."""
    if isinstance(x, dict):
        return {k: _copy_plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_copy_plain(v) for v in x]
    return x


#: (base Params, its to_dict) of the last call: a sweep makes every point from one base.
_LAST_BASE: list = [None, None]


def point_params_dict(base: params_mod.Params, values: dict) -> dict:
    """The parameter set of a point as a nested dict (unvalidated: a combination may break a
    cross-field rule, which the task reports as an inconclusive row). Its sections are new
    dicts; values inside them (lists of the base set) may be shared with later points, so a
    caller must not mutate them in place (``params.from_dict`` and JSON do not)."""
    if _LAST_BASE[0] is not base:   # identity, not ==: 0.0 == -0.0 but their dicts differ
        _LAST_BASE[:] = [base, params_mod.to_dict(base)]
    base_dict = _LAST_BASE[1]
    # copy on write: the sections a point changes are copied, the others are fresh copies only
    # of their top level (their values, plain data, are shared with the cached base)
    data = {name: dict(table) if isinstance(table, dict) else _copy_plain(table)
            for name, table in base_dict.items()}
    for field, value in values.items():
        section, key = field.split(".", 1)
        data[section][key] = _copy_plain(value)
    return data


def point_key(params_dict: dict, analyses, version: str | None = None) -> str:
    """SHA-256 (hex, 32 characters) of the point's parameter set, the analyses and the code."""
    canon = json.dumps({"params": params_dict, "analyses": list(analyses),
                        "code": version or code_version()},
                       sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(canon.encode()).hexdigest()[:32]


def _grid(spec: SweepSpec) -> list[dict]:
    fields = [a.field for a in spec.axes]
    return [dict(zip(fields, combo)) for combo in itertools.product(*(a.values for a in spec.axes))]


def _samples(spec: SweepSpec) -> list[dict]:
    import numpy as np
    from scipy.stats import qmc

    s = spec.sampling
    d = len(s.bounds)
    if s.method == "sobol":
        engine = qmc.Sobol(d, scramble=True, seed=spec.seed)
        with warnings.catch_warnings():   # balance needs 2^m points; any count is allowed
            warnings.simplefilter("ignore", UserWarning)
            unit = engine.random(s.samples)
    else:
        unit = qmc.LatinHypercube(d, seed=spec.seed).random(s.samples)
    types = sweepable_fields()
    out = []
    for row in unit:
        point = {}
        for (field, lo, hi), u in zip(s.bounds, row):
            if field in s.log:
                x = float(np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
            else:
                x = float(lo + u * (hi - lo))
            x = min(max(x, lo), hi)   # rounding in exp/log must not leave the box
            point[field] = int(round(x)) if types[field] is int else x
        out.append(point)
    return out


def generate_points(spec: SweepSpec) -> list[Point]:
    """Every point of ``spec`` in a fixed order (grid: the first axis varies slowest; samples:
    the qmc sequence from ``sweep.seed``), each with its resume key.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`~cno_analysis.sweep.spec.load` / ``loads``.

    Returns
    -------
    list of Point
        ``index``, ``values`` (field -> value) and ``key`` (a hash of the point's parameter
        set, its analyses and the code version: what ``--resume`` matches).

    Raises
    ------
    ParameterError
        Two sampled points coincide after rounding the integer fields.

    Examples
    --------
    >>> from cno_analysis.sweep.spec import loads
    >>> spec = loads('[axes]\\n"potential.c_r" = { values = [0.5, 2.0] }\\n'
    ...              '"formation.n_robots" = { values = [10, 20] }\\n')
    >>> [p.values for p in generate_points(spec)]   # doctest: +NORMALIZE_WHITESPACE
    [{'potential.c_r': 0.5, 'formation.n_robots': 10}, {'potential.c_r': 0.5, 'formation.n_robots': 20},
     {'potential.c_r': 2.0, 'formation.n_robots': 10}, {'potential.c_r': 2.0, 'formation.n_robots': 20}]
    """
    raw = _grid(spec) if spec.sampling is None else _samples(spec)
    version = code_version()
    points = [Point(i, values, point_key(point_params_dict(spec.base, values), spec.analyses,
                                         version))
              for i, values in enumerate(raw)]
    seen: dict[str, int] = {}
    for p in points:
        if p.key in seen:   # only integer fields can coincide (grid values are distinct)
            raise ParameterError("sampling.samples", spec.n_points,
                                 f"gives point {p.index} equal to point {seen[p.key]} after "
                                 "rounding the integer fields; use fewer samples or [axes]")
        seen[p.key] = p.index
    return points
