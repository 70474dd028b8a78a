"""One JSON rule for every output: NaN is null, +-inf the strings "inf" / "-inf"."""

from __future__ import annotations

import json
import math
import pathlib
import re

import numpy as np

from cno_analysis.check import CheckResult
from cno_analysis.jsonio import dumps, json_safe
from cno_analysis.status import PASS, Check

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "cno_analysis"


def test_the_rule():
    obj = {"nan": math.nan, "inf": np.float64(np.inf), "ninf": -math.inf,
           "arr": np.array([1.0, np.nan]), "i": np.int64(3), 4: (1, 2)}
    assert json.loads(dumps(obj)) == {"nan": None, "inf": "inf", "ninf": "-inf",
                                      "arr": [1.0, None], "i": 3, "4": [1, 2]}


def test_check_and_report_agree_on_nan():
    """check --json and report.json (which embeds the check object) write one NaN the same way."""
    from cno_analysis.report.assemble import Report

    result = CheckResult(PASS, [Check("s", PASS, "")], {"s": {"d": math.nan, "e": math.inf}})
    rep = Report(params=None, source=None, check=result, sections=[], figures={}, captions={})
    check_json = json.loads(dumps(result.to_dict()))
    assert check_json["s"] == {"d": None, "e": "inf"}
    assert json_safe({"d": math.nan}) == {"d": None}
    assert check_json["s"] == json.loads(dumps(rep.check.to_dict()))["s"]


def test_no_output_writer_has_its_own_rule():
    """Only jsonio decides how a non-finite number is written (certify/store's cache keys and
    sweep's journal, which round-trips NaN for pyarrow, are not outputs)."""
    allowed = {"jsonio.py", "certify/store.py", "sweep/store.py"}
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel in allowed:
            continue
        text = path.read_text(encoding="utf-8")
        if re.search(r"allow_nan\s*=|def _?json_safe|isnan\(.*\)\s*else\s*\(\"inf\"", text):
            offenders.append(rel)
    assert not offenders, offenders
