"""JSON Schemas (draft 2020-12) of the JSON the commands write (docs/interface.md).

==============  ==================================  ===============================
name            document                            ``schema`` key
==============  ==================================  ===============================
``check``       ``cno-analysis check --json``       ``cno-analysis/check/1``
``prove``       ``cno-analysis prove --json``       ``cno-analysis/prove/1``
``summary``     ``simulate``'s ``summary.json``     ``cno-analysis/simulate/1``
``report``      ``report``'s ``report.json``        ``cno-analysis/check/1`` + ``report``
==============  ==================================  ===============================

The files ship in the package (``cno_analysis/schemas/*.json``), so a user's CI can validate
against the installed version: ``python -c "from cno_analysis import schemas;
schemas.validate(json.load(open('check.json')), 'check')"``. Validation needs ``jsonschema``
(the ``test`` extra).
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

__all__ = ["NAMES", "path", "load", "validate"]

NAMES = ("check", "prove", "summary", "report")
_DIR = Path(__file__).resolve().parent


def path(name: str) -> Path:
    """The schema file of ``name`` (one of :data:`NAMES`).

    Parameters
    ----------
    name : str
        ``"check"``, ``"prove"``, ``"summary"`` or ``"report"``.

    Returns
    -------
    Path
        ``cno_analysis/schemas/<name>.json`` in the installed package.

    Raises
    ------
    ValueError
        ``name`` is not one of :data:`NAMES`.

    Examples
    --------
    >>> path("check").name
    'check.json'
    """
    if name not in NAMES:
        raise ValueError(f"`name` must be one of {', '.join(NAMES)}, got {name!r}")
    return _DIR / f"{name}.json"


@lru_cache(maxsize=None)
def _loaded(name: str) -> dict:
    return json.loads(path(name).read_text(encoding="utf-8"))


def load(name: str) -> dict:
    """The schema of ``name`` as a dict (a fresh copy).

    Parameters
    ----------
    name : str
        One of :data:`NAMES`.

    Returns
    -------
    dict
        The JSON Schema (draft 2020-12); changing it does not change later calls.

    Raises
    ------
    ValueError
        ``name`` is not one of :data:`NAMES`.

    Examples
    --------
    >>> load("check")["properties"]["verdict"]["enum"]
    ['pass', 'fail', 'inconclusive']
    """
    return json.loads(json.dumps(_loaded(name)))


def validate(document: Any, name: str) -> None:
    """Validate ``document`` (parsed JSON) against the schema ``name``.

    Parameters
    ----------
    document : dict
        Parsed JSON (``json.load``), e.g. the output of ``check --json``.
    name : str
        One of :data:`NAMES`.

    Returns
    -------
    None
        Returns quietly when ``document`` is valid.

    Raises
    ------
    jsonschema.ValidationError
        The document does not follow the schema (the message names the path and the rule).
    ImportError
        ``jsonschema`` is not installed (``pip install 'cno-analysis[test]'``).
    ValueError
        ``name`` is not one of :data:`NAMES`.

    Examples
    --------
    >>> from cno_analysis import schemas
    >>> schemas.validate({"schema": "cno-analysis/prove/1", "claims": [{"id": "x",
    ...     "statement": "s", "verdict": "holds", "condition": None, "evidence": {}}]}, "prove")
    """
    import jsonschema

    schema = _loaded(name)
    if name == "report":   # its $ref names the check schema: embed it as a schema resource
        schema = {**schema, "$defs": {"check": _loaded("check")}}
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    cls(schema, format_checker=cls.FORMAT_CHECKER).validate(document)
