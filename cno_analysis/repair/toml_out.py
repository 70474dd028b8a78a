"""The repaired parameter set as TOML, with a comment on every changed field (old -> new).

Built on :func:`cno_analysis.params.to_toml`, so the text reads back to the same
:class:`~cno_analysis.params.Params` (the comments are TOML comments).
"""

from __future__ import annotations

from ..params import Params, to_toml
from ..params.tomlio import toml_value

__all__ = ["repaired_toml"]


def repaired_toml(params: Params, changes: dict, header: list[str] | None = None) -> str:
    """TOML of ``params``; each field of ``changes`` (``{"section.key": [old, new]}``) gets
    ``# repaired: old -> new`` at the end of its line; ``header`` lines open the file as
    comments.

    Parameters
    ----------
    params : Params
        The repaired set (:attr:`RepairResult.params`).
    changes : dict
        ``{"potential.c_r": [old, new], ...}`` (:attr:`RepairResult.changes`).
    header : list of str, optional
        Comment lines at the top.

    Returns
    -------
    str
        TOML that :func:`cno_analysis.params.loads` reads back to ``params``.

    Raises
    ------
    ParameterError
        ``params`` is not a :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT, loads
    >>> q = DEFAULT.replace(potential={"c_r": 2.0})
    >>> text = repaired_toml(q, {"potential.c_r": [1.0, 2.0]}, header=["repaired"])
    >>> [l for l in text.splitlines() if "c_r" in l or l.startswith("#")]
    ['# repaired', 'c_r = 2.0  # repaired: 1.0 -> 2.0']
    >>> loads(text) == q
    True
    """
    lines = [f"# {h}" for h in (header or [])]
    section = None
    for line in to_toml(params).splitlines():
        stripped = line.strip()
        if stripped.startswith("[") and not stripped.startswith("[["):
            section = stripped.strip("[]")
        elif stripped.startswith("[["):
            section = None
        elif section and "=" in line:
            key = line.split("=", 1)[0].strip()
            dotted = f"{section}.{key}"
            if dotted in changes:
                old, new = changes[dotted]
                line = f"{line}  # repaired: {toml_value(old)} -> {toml_value(new)}"
        lines.append(line)
    return "\n".join(lines) + "\n"
