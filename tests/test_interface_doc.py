"""docs/interface.md documents the whole interface and README points to it (a user's clone has
no ../shared/): every command-line option, parameter field, check name and contract key that
the code really has appears in it."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
from pathlib import Path

import pytest

from cno_analysis import cli, params, schemas

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "interface.md").read_text(encoding="utf-8")


def test_readme_points_into_the_repository():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "../shared" not in readme
    assert "docs/interface.md" in readme


def _options():
    parser = cli.build_parser()
    found = {o for a in parser._actions for o in a.option_strings}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found.add(name)
                found |= {o for a in sub._actions for o in a.option_strings if o != "-h"}
    return found - {"-h", "--help"}


def test_every_command_and_option_is_documented():
    options = _options()
    assert {"check", "simulate", "report", "prove", "--json", "--out", "--animate",
            "--version"} <= options
    for opt in options:
        assert re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", DOC), opt


def test_every_parameter_field_is_documented():
    for section in dataclasses.fields(params.Params):
        if section.name == "obstacles":
            assert "[[obstacles]]" in DOC and "type = \"circle\"" in DOC
            continue
        assert f"[{section.name}]" in DOC
        for f in dataclasses.fields(getattr(params.DEFAULT, section.name)):
            assert re.search(rf"^{f.name} = ", DOC, re.MULTILINE), f"{section.name}.{f.name}"


@pytest.mark.parametrize("report", sorted(p.name for p in (ROOT / "reports").iterdir()
                                          if (p / "report.json").exists()))
def test_every_check_name_and_section_key_of_real_outputs_is_documented(report):
    d = json.loads((ROOT / "reports" / report / "report.json").read_text())
    for c in d["checks"]:
        assert f"`{c['name']}`" in DOC, c["name"]
    for section in d["report"]["sections"]:
        assert f"`{section}`" in DOC, section


def test_every_required_key_of_the_schemas_is_documented():
    for name in schemas.NAMES:
        s = schemas.load(name)
        required = set(s.get("required", []))
        for prop in s.get("properties", {}).values():
            if isinstance(prop, dict):
                required |= set(prop.get("required", []))
                for sub in prop.get("properties", {}).values():
                    if isinstance(sub, dict) and "required" in sub:
                        required |= set(sub["required"])
        for key in required:
            assert re.search(rf"(?<![\w]){re.escape(key)}(?![\w])", DOC), (name, key)
