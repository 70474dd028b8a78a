"""Status vocabulary shared by every analysis, certificate and check.

Callers branch on these constants, never on NaN or None. A check is ``PASS`` only when its
analysis succeeded *and* its evidence was validated; solver trouble, a failed re-check or an
internal error is ``INCONCLUSIVE``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

PASS = "pass"
FAIL = "fail"
INCONCLUSIVE = "inconclusive"
STATUSES = (PASS, FAIL, INCONCLUSIVE)

__all__ = ["PASS", "FAIL", "INCONCLUSIVE", "STATUSES", "Check", "CheckSection", "combine"]


@dataclass(frozen=True)
class Check:
    """One named check of ``cno-analysis check``: ``status`` in :data:`STATUSES` and the numbers
    behind it in ``detail``."""

    name: str
    status: str
    detail: str

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"`status` must be one of {STATUSES}, got {self.status!r}")

    def to_dict(self) -> dict:
        return {"name": self.name, "status": self.status, "detail": self.detail}


@dataclass(frozen=True)
class CheckSection:
    """What one analysis contributes to ``check``: a JSON section under ``key`` and its checks."""

    key: str
    data: dict[str, Any]
    checks: list[Check] = field(default_factory=list)


def combine(statuses) -> str:
    """Overall verdict: ``fail`` if any check failed, else ``inconclusive`` if any was, else
    ``pass``. An empty list is ``inconclusive`` (nothing was verified)."""
    statuses = list(statuses)
    if not statuses:
        return INCONCLUSIVE
    if FAIL in statuses:
        return FAIL
    if INCONCLUSIVE in statuses:
        return INCONCLUSIVE
    return PASS
