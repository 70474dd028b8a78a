"""Storage of sweep rows: ``results.parquet`` (pyarrow) and a journal of finished rows.

Every batch of rows that comes back from a worker is appended at once to ``.journal.jsonl``
(one JSON line per row, one write per batch, flushed and fsynced), so a kill loses at most the
tasks in flight. ``results.parquet`` is rewritten from all rows at most every
:data:`FLUSH_SECONDS` (and every :data:`FLUSH_COST_FACTOR` times its last rewrite's duration)
and at the end, under a temporary name then renamed, so it is always
whole; its schema metadata carries the axes, the analyses, the base set and the SPEC, which is
all the figures need. Reading merges the Parquet file and the journal and keeps one row per
point key.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..fileio import atomic_path
from ..jsonio import dumps

__all__ = ["RESULTS", "JOURNAL", "SUMMARY", "METADATA_KEY", "FLUSH_SECONDS",
           "FLUSH_COST_FACTOR", "RowStore",
           "read_rows", "read_rows_file", "read_metadata", "write_parquet", "arrow_schema"]

RESULTS = "results.parquet"
JOURNAL = ".journal.jsonl"
SUMMARY = "summary.json"
METADATA_KEY = b"cno-analysis.sweep"
#: results.parquet is rewritten at most this often while a sweep runs (the journal holds the
#: rows in between) ...
FLUSH_SECONDS = 2.0
#: ... and at most once per this many times its last rewrite took: a rewrite costs in
#: proportion to the rows stored, so a long sweep spends at most ~5 % of the driver on it.
FLUSH_COST_FACTOR = 20.0


def _column_type(name: str, values):
    import pyarrow as pa

    from .task import RESULT_COLUMNS, parameter_columns

    params = parameter_columns()
    if name in ("point_index",):
        return pa.int64()
    if name in params:
        return pa.int64() if params[name] is int else pa.float64()
    if name in RESULT_COLUMNS:
        typ = RESULT_COLUMNS[name][3]
        return {bool: pa.bool_(), int: pa.int64(), float: pa.float64(), str: pa.string()}[typ]
    if name == "seconds" or name.startswith("seconds."):
        return pa.float64()
    return pa.string()


def _order(names) -> list[str]:
    """A stable column order: identity, parameters, verdict, statuses, numbers, timings."""
    from .task import RESULT_COLUMNS, parameter_columns

    first = ["point_index", "point_key"]
    params = [c for c in parameter_columns() if c in names]
    status = sorted(c for c in names if c.startswith("status."))
    secs = sorted(c for c in names if c.startswith("seconds."))
    mid = ["verdict"] + status + [c for c in RESULT_COLUMNS if c in names]
    last = ["error", "seconds"] + secs + ["code_version"]
    known = set(first + params + mid + last)
    rest = sorted(c for c in names if c not in known)
    return [c for c in first + params + mid + rest + last if c in names]


def arrow_schema(rows, metadata: dict | None = None):
    """The pyarrow schema of ``rows`` (the union of their columns, typed by name)."""
    import pyarrow as pa

    names: set[str] = set()
    for r in rows:
        names.update(r)
    fields = [pa.field(n, _column_type(n, None)) for n in _order(names)]
    meta = None if metadata is None else {METADATA_KEY: dumps(metadata, indent=None).encode()}
    return pa.schema(fields, metadata=meta)


def write_parquet(path: Path, rows: list[dict], metadata: dict) -> None:
    """Write ``rows`` (sorted by point index) to ``path`` whole: temporary name, then rename."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(rows, key=lambda r: r["point_index"])
    schema = arrow_schema(rows, metadata)
    table = pa.Table.from_pylist(rows, schema=schema)   # columns missing in a row are null
    with atomic_path(path, prefix=".results-") as tmp:
        pq.write_table(table, tmp)


def read_metadata(path) -> dict:
    """The sweep metadata stored in a results.parquet (``{}`` when absent)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(METADATA_KEY)
    return json.loads(raw) if raw else {}


def _decode(value):
    # journals of earlier versions wrote non-finite floats as {"float": "inf"}
    if isinstance(value, dict) and set(value) == {"float"}:
        return float(value["float"])
    return value


_JOURNAL_ENCODER = json.JSONEncoder(allow_nan=True, separators=(",", ":"))


def read_rows_file(path) -> list[dict]:
    """Every row of one Parquet file."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def read_rows(out_dir) -> list[dict]:
    """Rows of ``out_dir``: results.parquet plus the journal, one per point key (the Parquet
    row wins; a torn last journal line, from a kill mid-write, is ignored)."""
    import pyarrow.parquet as pq

    out = Path(out_dir)
    rows: dict[str, dict] = {}
    if (out / RESULTS).exists():
        for r in pq.read_table(out / RESULTS).to_pylist():
            rows[r["point_key"]] = r
    if (out / JOURNAL).exists():
        with open(out / JOURNAL, encoding="utf-8") as fh:
            for line in fh:
                try:
                    r = json.loads(line)
                except ValueError:
                    continue
                if isinstance(r, dict) and "point_key" in r:
                    rows.setdefault(r["point_key"], {k: _decode(v) for k, v in r.items()})
    return list(rows.values())


class RowStore:
    """The rows of one sweep while it runs: journal appends per batch, periodic Parquet writes.

    ``add`` refuses a second row for a key it already holds, so a task that Dask runs twice
    (its worker died after finishing it) still gives one row per point.
    """

    def __init__(self, out_dir, metadata: dict, rows=()):
        self.dir = Path(out_dir)
        self.metadata = metadata
        self.rows: dict[str, dict] = {r["point_key"]: r for r in rows}
        self._journal = open(self.dir / JOURNAL, "a", encoding="utf-8")
        self._dirty = False
        self._last_flush = 0.0
        self._flush_cost = 0.0

    def __contains__(self, key: str) -> bool:
        return key in self.rows

    def add(self, batch: list[dict]) -> int:
        """Store the new rows of ``batch``; returns how many were new."""
        new = [r for r in batch if r["point_key"] not in self.rows]
        if not new:
            return 0
        # one C-encoder call a row; non-finite floats as NaN / Infinity, which json.loads
        # reads back (the journal is this module's own file, never read by users)
        text = "".join(_JOURNAL_ENCODER.encode(r) + "\n" for r in new)
        self._journal.write(text)
        self._journal.flush()
        os.fsync(self._journal.fileno())
        for r in new:
            self.rows[r["point_key"]] = r
        self._dirty = True
        return len(new)

    def flush(self, now: float | None = None, force: bool = False) -> None:
        """Rewrite results.parquet if rows were added and it is time (or ``force``); the
        journal is emptied only after the Parquet file holds every row."""
        import time

        now = time.monotonic() if now is None else now
        wait = max(FLUSH_SECONDS, FLUSH_COST_FACTOR * self._flush_cost)
        if not self.rows or not (force or (self._dirty and now - self._last_flush >= wait)):
            return
        t0 = time.perf_counter()
        write_parquet(self.dir / RESULTS, list(self.rows.values()), self.metadata)
        self._journal.truncate(0)
        self._journal.seek(0)
        self._dirty = False
        self._last_flush = now
        self._flush_cost = time.perf_counter() - t0

    def close(self) -> None:
        self._journal.close()
        if (self.dir / JOURNAL).exists() and (self.dir / JOURNAL).stat().st_size == 0:
            (self.dir / JOURNAL).unlink()
