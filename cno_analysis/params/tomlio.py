"""Parameter files: TOML in (:func:`load`, :func:`loads`) and out (:func:`to_toml`)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from ..errors import InputError
from .paramset import DEFAULT, Params, from_dict, to_dict
from .sections import SECTIONS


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


def toml_value(v: Any) -> str:
    """One TOML value: booleans, strings, numbers (``inf``), lists."""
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
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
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
    for name in SECTIONS:
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in data[name].items())
        lines.append("")
    for obstacle in data["obstacles"]:
        lines.append("[[obstacles]]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in obstacle.items())
        lines.append("")
    return "\n".join(lines)
