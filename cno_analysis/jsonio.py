"""The one JSON rule of every output (``check --json``, report.json, ``prove --json``,
``repair --json``, summary.json of simulate and sweep): standard JSON, no NaN literals.

- NaN (no value) is ``null``;
- +inf / -inf are the strings ``"inf"`` / ``"-inf"`` (a real limit, such as an infinite
  sensing distance, must stay distinguishable from "no value");
- numpy arrays and scalars become lists and Python numbers; mapping keys become strings.

docs/interface.md s. 2 states the rule; every schema under ``cno_analysis/schemas`` allows
``null`` and the two strings where a number may be non-finite.
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["json_safe", "dumps"]


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float and numpy value replaced by the rule above.

    Parameters
    ----------
    obj : any
        Nested dicts, lists and tuples of numbers, strings, booleans, None and numpy values.

    Returns
    -------
    any
        The same structure, ready for ``json.dumps(..., allow_nan=False)``; objects of other
        types are returned unchanged (for ``json.dumps`` to refuse).

    Examples
    --------
    >>> import numpy as np
    >>> json_safe({"x": np.array([1.0, np.inf, np.nan]), 2: np.float64(0.5)})
    {'x': [1.0, 'inf', None], '2': 0.5}
    """
    if isinstance(obj, float):   # np.float64 too: it is a float
        obj = float(obj)
        if math.isfinite(obj):
            return obj
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    tolist = getattr(obj, "tolist", None)   # numpy arrays and scalars, without importing numpy
    if tolist is not None and type(obj).__module__ == "numpy":
        return json_safe(tolist())
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """``json.dumps`` of :func:`json_safe` (``obj``), refusing anything the rule does not cover.

    Examples
    --------
    >>> dumps({"d": float("nan"), "s_d": float("inf")}, indent=None)
    '{"d": null, "s_d": "inf"}'
    """
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)
