"""Sweep specifications (docs/interface.md s. 8): TOML in, a validated :class:`SweepSpec` out.

All validation lives here, like :mod:`cno_analysis.params` for parameter files: the first field
that breaks its rule raises :class:`~cno_analysis.errors.ParameterError` naming the field, the
value and the rule (``axes."potential.c_r".log_range: must be [lo, hi, n] with 0 < lo < hi,
got [-1.0, 2.0, 5]``), which the CLI turns into one line and exit code 2 before any work.

Axis values are checked one by one against the parameter rules (``potential.c_r = -1`` on an
axis is a bad SPEC); a *combination* that breaks a cross-field rule (``l_r == l_a`` where two
axes meet) is not: that point becomes an ``inconclusive`` row naming the rule.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import params as params_mod
from ..errors import InputError, ParameterError
from ..params.rules import suggest
from ..params.sections import SECTIONS

__all__ = ["ANALYSES", "DEFAULT_ANALYSES", "SAMPLING_METHODS", "MAX_POINTS", "Axis",
           "Sampling", "SweepSpec", "sweepable_fields", "load", "loads", "from_dict"]

#: check's analyses (``check.PROVIDERS``) plus two cheap parts of them, run by ``sweep.task``.
ANALYSES = ("audit", "pair", "theorem1", "tracking", "formation", "scalability", "scenario",
            "scalability.verdict", "tracking.analytic", "safety")
#: The default of ``sweep.analyses`` (docs/interface.md s. 8).
DEFAULT_ANALYSES = ("pair", "theorem1", "scalability", "tracking")
SAMPLING_METHODS = ("sobol", "latin")
#: Largest sweep accepted: the driver keeps every row in memory (about 1 kB each).
MAX_POINTS = 1_000_000
#: Default per-point time limit in seconds (``sweep.timeout``).
DEFAULT_TIMEOUT = 600.0

_SWEEP_KEYS = ("base", "analyses", "seed", "timeout")
_SAMPLING_KEYS = ("method", "samples", "bounds", "log")
_AXIS_KINDS = ("values", "range", "log_range")


def sweepable_fields() -> dict[str, type]:
    """Dotted parameter fields an axis may name, with their type (``float`` or ``int``).

    Every numeric scalar field of the single-table sections of a parameter file (vectors,
    strings, booleans and ``[[obstacles]]`` are not swept).
    """
    out: dict[str, type] = {}
    for section, cls in SECTIONS.items():
        default = cls()
        for f in dataclasses.fields(cls):
            value = getattr(default, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            out[f"{section}.{f.name}"] = int if isinstance(value, int) else float
    return out


@dataclass(frozen=True)
class Axis:
    """One grid axis: the dotted field and its values in order."""

    field: str
    kind: str            # "values" | "range" | "log_range"
    values: tuple


@dataclass(frozen=True)
class Sampling:
    """Quasi-random points (scipy.stats.qmc) in a box; ``log`` fields are sampled in log space."""

    method: str
    samples: int
    bounds: tuple[tuple[str, float, float], ...]
    log: tuple[str, ...]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the base set, the analyses, and either grid axes or a sampling."""

    base: params_mod.Params
    base_path: str | None
    analyses: tuple[str, ...]
    seed: int
    timeout: float
    axes: tuple[Axis, ...] = ()
    sampling: Sampling | None = None
    source_text: str = ""

    @property
    def fields(self) -> tuple[str, ...]:
        """The swept fields, in the order of the SPEC."""
        if self.sampling is not None:
            return tuple(b[0] for b in self.sampling.bounds)
        return tuple(a.field for a in self.axes)

    @property
    def log_fields(self) -> tuple[str, ...]:
        """Fields spaced logarithmically (``log_range`` axes, ``sampling.log``): figures draw
        them on log scales."""
        if self.sampling is not None:
            return self.sampling.log
        return tuple(a.field for a in self.axes if a.kind == "log_range")

    @property
    def n_points(self) -> int:
        if self.sampling is not None:
            return self.sampling.samples
        return math.prod(len(a.values) for a in self.axes)


# ----------------------------------------------------------------------------- rules


def _axis_name(field: str) -> str:
    return f'axes."{field}"'


def _number(fq: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(fq, v, "must be a finite number")
    return float(v)


def _count(fq: str, v: Any, minimum: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ParameterError(fq, v, "must be an integer")
    if not minimum <= v <= MAX_POINTS:
        raise ParameterError(fq, v, f"must be in [{minimum}, {MAX_POINTS}]")
    return v


def _field(fq: str, name: Any, known: dict[str, type]) -> str:
    if not isinstance(name, str) or name not in known:
        hint = suggest(name, list(known)) if isinstance(name, str) else ""
        raise ParameterError(fq, name, "must be a numeric parameter field such as "
                                       f'"potential.c_r"{hint}')
    return name


def _check_value(fq: str, field: str, value, base: params_mod.Params, swept=()) -> None:
    """Refuse a value that breaks its parameter rule with the base elsewhere, unless the rule
    involves another swept field (``l_r != l_a`` with both swept): that is decided per point."""
    section, key = field.split(".", 1)
    try:
        base.replace(**{section: {key: value}})
    except ParameterError as exc:
        if exc.field != field or any(o != field and o in exc.rule for o in swept):
            return
        raise ParameterError(fq, value, f"{field} {exc.rule}") from None


def _grid_values(fq: str, kind: str, raw: Any, typ: type) -> tuple:
    if kind == "values":
        if not isinstance(raw, list) or not raw:
            raise ParameterError(fq, raw, "must be a non-empty list of numbers")
        vals = []
        for i, v in enumerate(raw):
            if typ is int:
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ParameterError(f"{fq}[{i}]", v, "must be an integer (the field is)")
                vals.append(int(v))
            else:
                vals.append(_number(f"{fq}[{i}]", v))
        if len(set(vals)) != len(vals):
            raise ParameterError(fq, raw, "must not repeat a value")
        return tuple(vals)
    if not isinstance(raw, list) or len(raw) != 3:
        raise ParameterError(fq, raw, "must be [lo, hi, n]")
    lo = _number(f"{fq}[0]", raw[0])
    hi = _number(f"{fq}[1]", raw[1])
    n = _count(f"{fq}[2]", raw[2], minimum=2)
    if not lo < hi:
        raise ParameterError(fq, raw, "must be [lo, hi, n] with lo < hi")
    import numpy as np

    if kind == "log_range":
        if not lo > 0:
            raise ParameterError(fq, raw, "must be [lo, hi, n] with 0 < lo < hi")
        grid = np.geomspace(lo, hi, n)
    else:
        grid = np.linspace(lo, hi, n)
    grid[0], grid[-1] = lo, hi   # both ends exactly as written
    if typ is int:
        ints = sorted(set(int(round(x)) for x in grid))
        if len(ints) != n:
            raise ParameterError(fq, raw, f"gives {n - len(ints)} repeated integer(s) after "
                                          "rounding (the field is an integer); use values")
        return tuple(ints)
    # 15 significant digits: 0.49999999999999994 is the 0.5 the user meant
    return tuple(float(f"{x:.15g}") for x in grid)


def _axes(raw: Any, known: dict[str, type], base) -> tuple[Axis, ...]:
    if not isinstance(raw, dict) or not raw:
        raise ParameterError("axes", raw, 'must be a non-empty table of "field" = {...}')
    parsed = []
    swept = tuple(raw)
    for field, desc in raw.items():
        fq = _axis_name(field)
        _field(fq, field, known)
        if not isinstance(desc, dict) or len(desc) != 1 or next(iter(desc)) not in _AXIS_KINDS:
            raise ParameterError(fq, desc, "must be one of { values = [...] }, "
                                           "{ range = [lo, hi, n] }, { log_range = [lo, hi, n] }")
        kind, value = next(iter(desc.items()))
        parsed.append((field, fq, kind, _grid_values(f"{fq}.{kind}", kind, value, known[field])))
    total = math.prod(len(vals) for *_, vals in parsed)
    if total > MAX_POINTS:   # before validating every value (1e5 of them take seconds)
        raise ParameterError("axes", f"{total} points", f"must give at most {MAX_POINTS} points")
    axes = []
    for field, fq, kind, vals in parsed:
        for v in vals:
            _check_value(f"{fq}.{kind}", field, v, base, swept)
        axes.append(Axis(field, kind, vals))
    return tuple(axes)


def _sampling(raw: Any, known: dict[str, type], base) -> Sampling:
    if not isinstance(raw, dict):
        raise ParameterError("sampling", raw, "must be a table ([sampling])")
    for key in raw:
        if key not in _SAMPLING_KEYS:
            raise ParameterError(f"sampling.{key}", raw[key], "is not a known key of [sampling]"
                                 + suggest(key, list(_SAMPLING_KEYS)))
    method = raw.get("method", "sobol")
    if method not in SAMPLING_METHODS:
        raise ParameterError("sampling.method", method, 'must be one of "sobol", "latin"'
                             + (suggest(method, list(SAMPLING_METHODS))
                                if isinstance(method, str) else ""))
    if "samples" not in raw:
        raise ParameterError("sampling.samples", None, "is required")
    samples = _count("sampling.samples", raw["samples"])
    bounds_raw = raw.get("bounds")
    if not isinstance(bounds_raw, dict) or not bounds_raw:
        raise ParameterError("sampling.bounds", bounds_raw,
                             'must be a non-empty table of "field" = [lo, hi]')
    log_raw = raw.get("log", [])
    if not isinstance(log_raw, list):
        raise ParameterError("sampling.log", log_raw, "must be a list of fields in bounds")
    for i, name in enumerate(log_raw):
        if name not in bounds_raw:
            raise ParameterError(f"sampling.log[{i}]", name, "must be a field of sampling.bounds")
    bounds = []
    for field, pair in bounds_raw.items():
        fq = f'sampling.bounds."{field}"'
        _field(fq, field, known)
        if not isinstance(pair, list) or len(pair) != 2:
            raise ParameterError(fq, pair, "must be [lo, hi]")
        lo, hi = _number(f"{fq}[0]", pair[0]), _number(f"{fq}[1]", pair[1])
        if not lo < hi:
            raise ParameterError(fq, pair, "must be [lo, hi] with lo < hi")
        if field in log_raw and not lo > 0:
            raise ParameterError(fq, pair, "must have lo > 0 (the field is in sampling.log)")
        if known[field] is int and not (float(lo).is_integer() and float(hi).is_integer()):
            raise ParameterError(fq, pair, "must be integers (the field is; samples are rounded)")
        for v in (lo, hi):  # the parameter rules hold on a box iff at both ends here
            _check_value(fq, field, int(v) if known[field] is int else v, base,
                         tuple(bounds_raw))
        bounds.append((field, lo, hi))
    return Sampling(method, samples, tuple(bounds), tuple(log_raw))


def from_dict(data: dict, *, source_dir: Path | None = None, source_text: str = "") -> SweepSpec:
    """Validate a parsed SPEC (docs/interface.md s. 8) and build :class:`SweepSpec`.

    Raises
    ------
    ParameterError
        The first field that breaks its rule.
    InputError
        The base parameter file cannot be read.
    """
    sweep = _sweep_table(data)
    base, base_path = _base(sweep.get("base"), source_dir)
    analyses = _analyses(sweep.get("analyses", list(DEFAULT_ANALYSES)))
    seed = sweep.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError("sweep.seed", seed, "must be an integer >= 0")
    timeout = sweep.get("timeout", DEFAULT_TIMEOUT)
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout > 0:
        raise ParameterError("sweep.timeout", timeout, "must be a number of seconds > 0")
    known = sweepable_fields()
    has_axes, has_sampling = "axes" in data, "sampling" in data
    if has_axes == has_sampling:
        raise ParameterError("axes", None if not has_axes else "[axes] and [sampling]",
                             "give exactly one of [axes] (a grid) or [sampling] (quasi-random "
                             "points)")
    axes: tuple[Axis, ...] = ()
    sampling = None
    if has_axes:
        axes = _axes(data["axes"], known, base)
        n = math.prod(len(a.values) for a in axes)
        if n > MAX_POINTS:
            raise ParameterError("axes", f"{n} points", f"must give at most {MAX_POINTS} points")
    else:
        sampling = _sampling(data["sampling"], known, base)
    # the analyses keep their order in check (PROVIDERS), whatever the SPEC's order
    ordered = tuple(a for a in ANALYSES if a in analyses)
    return SweepSpec(base=base, base_path=base_path, analyses=ordered, seed=seed,
                     timeout=float(timeout), axes=axes, sampling=sampling,
                     source_text=source_text)


def _sweep_table(data: dict) -> dict:
    """The ``[sweep]`` table, after refusing unknown sections and keys."""
    for name, value in data.items():
        if name not in ("sweep", "axes", "sampling"):
            raise ParameterError(name, value, "is not a known section of a sweep SPEC (sweep, "
                                 "axes, sampling)"
                                 + suggest(name, ["sweep", "axes", "sampling"]))
    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ParameterError("sweep", sweep, "must be a table ([sweep])")
    for key in sweep:
        if key not in _SWEEP_KEYS:
            raise ParameterError(f"sweep.{key}", sweep[key], "is not a known key of [sweep]"
                                 + suggest(key, list(_SWEEP_KEYS)))
    return sweep


def _base(base_path: Any, source_dir: Path | None) -> tuple[params_mod.Params, str | None]:
    """The base parameter set of ``sweep.base`` (the default without one) and its path."""
    if base_path is not None:
        if not isinstance(base_path, str) or not base_path:
            raise ParameterError("sweep.base", base_path, "must be a path to a parameter file")
        resolved = Path(base_path)
        if not resolved.is_absolute() and source_dir is not None:
            resolved = source_dir / resolved   # relative to the SPEC, like an include
        try:
            base = params_mod.load(resolved)
        except ParameterError as exc:
            raise ParameterError(f"sweep.base ({resolved}): {exc.field}", exc.value,
                                 exc.rule) from None
        except InputError as exc:
            raise InputError(f"sweep.base: {exc}") from None
        base_path = str(resolved)
    else:
        base = params_mod.DEFAULT
    return base, base_path


def _analyses(analyses: Any) -> list:
    """``sweep.analyses``: a non-empty list of :data:`ANALYSES`, none repeated or included in
    another."""
    if not isinstance(analyses, list) or not analyses:
        raise ParameterError("sweep.analyses", analyses, "must be a non-empty list of "
                             + ", ".join(f'"{a}"' for a in ANALYSES))
    for i, a in enumerate(analyses):
        if a not in ANALYSES:
            raise ParameterError(f"sweep.analyses[{i}]", a, "must be one of "
                                 + ", ".join(f'"{x}"' for x in ANALYSES)
                                 + (suggest(a, list(ANALYSES))
                                    if isinstance(a, str) else ""))
    if len(set(analyses)) != len(analyses):
        raise ParameterError("sweep.analyses", analyses, "must not repeat an analysis")
    for whole, part in (("scalability", "scalability.verdict"),
                        ("tracking", "tracking.analytic"), ("scenario", "safety")):
        if whole in analyses and part in analyses:
            raise ParameterError("sweep.analyses", analyses, f'must not hold both "{whole}" '
                                 f'and "{part}" (the first includes the second)')
    return analyses


def loads(text: str, source: str = "<string>", source_dir: Path | None = None) -> SweepSpec:
    """Parse SPEC text; see :func:`from_dict`.

    Parameters
    ----------
    text : str
        The SPEC's TOML: ``[sweep]`` (base set, analyses, sampling), ``[axes]`` (docs/interface.md
        s. 5).
    source : str
        Name quoted in the messages.
    source_dir : Path, optional
        Folder a relative ``sweep.base`` is taken from.

    Returns
    -------
    SweepSpec
        ``fields`` (the axes), ``n_points``, ``analyses``, ``base`` (a :class:`Params`).

    Raises
    ------
    InputError
        Malformed TOML (quoting ``source`` and the parser's location).
    ParameterError
        A field breaks its rule.

    Examples
    --------
    >>> s = loads('[axes]\\n"potential.c_r" = { values = [0.5, 2.0] }\\n'
    ...           '"formation.n_robots" = { values = [10, 20, 30] }\\n')
    >>> s.fields, s.n_points
    (('potential.c_r', 'formation.n_robots'), 6)
    >>> loads('[axes]\\n"potential.l_r" = { values = [1.0] }\\n')     # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    cno_analysis.errors.ParameterError: ...
    """
    from ..params import parse_toml

    return from_dict(parse_toml(text, source), source_dir=source_dir, source_text=text)


def load(path: str | Path) -> SweepSpec:
    """Read a SPEC file; a relative ``sweep.base`` is taken relative to the SPEC's folder.

    Parameters
    ----------
    path : str or Path
        The SPEC file (UTF-8 TOML).

    Returns
    -------
    SweepSpec
        See :func:`loads`.

    Raises
    ------
    InputError
        The file is missing, unreadable or not TOML.
    ParameterError
        A field breaks its rule.

    Examples
    --------
    >>> from cno_analysis.resources import examples_dir
    >>> load(examples_dir() / "sweep_hstability.toml").n_points     # 6 x 6 x 2 grid
    72
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a directory, expected a TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read: {exc}") from None
    return loads(text, source=str(p), source_dir=p.parent)
