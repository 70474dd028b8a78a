"""One section of a report: text, a table and figures (filled by the ``sections_*`` modules
and by the sections of other products, such as :mod:`.sweep_section`)."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Section"]


@dataclass
class Section:
    """One section of the report.

    Attributes
    ----------
    key, title : str
    available : bool
        False when the analysis behind it is missing or failed; ``reason`` says why.
    reason : str
    text : list of str
        Paragraphs (plain text; the writers escape it).
    table : list of (str, str)
        Label / value rows.
    figures : list of str
        Figure names (keys of :attr:`Report.figures`).
    data : dict
        The numbers the section shows, for ``report.json``.
    """

    key: str
    title: str
    available: bool = True
    reason: str = ""
    text: list[str] = field(default_factory=list)
    table: list[tuple[str, str]] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"title": self.title, "available": self.available, "reason": self.reason,
                "text": self.text, "table": [list(r) for r in self.table],
                "figures": [f"figures/{f}.png" for f in self.figures], "data": self.data}
