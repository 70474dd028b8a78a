"""What an install gets: the lock covers pyproject.toml, every imported package is declared,
and a wheel carries the files the commands read (proofs/, examples/, schemas, py.typed)."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _declared() -> list[Requirement]:
    proj = _pyproject()["project"]
    return [Requirement(r) for r in proj["dependencies"] + proj["optional-dependencies"]["test"]]


def _locked() -> dict[str, str]:
    text = (ROOT / "requirements" / "lock.txt").read_text(encoding="utf-8")
    return {canonicalize_name(m[1]): m[2]
            for m in re.finditer(r"^([A-Za-z0-9_.\-]+)==([^\s;\\]+)", text, re.MULTILINE)}


def test_the_lock_pins_every_declared_dependency_within_its_range():
    # a branch that adds a dependency without `bash requirements/refresh` fails here
    locked = _locked()
    for req in _declared():
        name = canonicalize_name(req.name)
        assert name in locked, f"{req.name} is in pyproject.toml but not in requirements/lock.txt"
        assert req.specifier.contains(locked[name], prereleases=True), (
            f"requirements/lock.txt pins {req.name}=={locked[name]}, outside {req}")


def test_the_lock_is_hashed_throughout():
    text = (ROOT / "requirements" / "lock.txt").read_text(encoding="utf-8")
    pins = re.findall(r"^[A-Za-z0-9_.\-]+==", text, re.MULTILINE)
    blocks = re.split(r"^(?=[A-Za-z0-9_.\-]+==)", text, flags=re.MULTILINE)[1:]
    assert len(pins) == len(blocks) > 10
    assert all("--hash=sha256:" in b for b in blocks)   # pip --require-hashes needs every one


def _third_party_imports() -> set[str]:
    names = set()
    files = [*(ROOT / "cno_analysis").rglob("*.py"), *(ROOT / "proofs").glob("*.py"),
             *(ROOT / "examples").glob("*.py")]
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    local = {"cno_analysis", "_scenarios"}
    return {n for n in names - local if n not in sys.stdlib_module_names}


#: imported only inside a function that says which extra it needs
OPTIONAL_IMPORTS = {"jsonschema": "test"}   # cno_analysis.schemas.validate


def test_every_imported_package_is_declared():
    # PIL (pillow) was imported by the figures without being declared
    proj = _pyproject()["project"]
    runtime = {canonicalize_name(Requirement(r).name) for r in proj["dependencies"]}
    for module, extra in OPTIONAL_IMPORTS.items():
        assert module in {Requirement(r).name for r in proj["optional-dependencies"][extra]}
        runtime.add(canonicalize_name(module))
    dists = metadata.packages_distributions()
    imported = _third_party_imports()
    assert {"numpy", "scipy", "casadi", "PIL"} <= imported   # the scan sees the imports
    undeclared = {m: dists.get(m) for m in imported
                  if not {canonicalize_name(d) for d in dists.get(m, [m])} & runtime}
    assert not undeclared, f"imported but not in pyproject.toml's dependencies: {undeclared}"


def test_a_wheel_carries_what_the_commands_read(tmp_path):
    # `pip install .` used to drop proofs/ and examples/: prove exited 2 and report lost the
    # paper's scenarios. The full install is run by .ci/wheel-install-check.
    # built from a copy: setuptools leaves build/ behind, whose stale files later wheels keep
    src = tmp_path / "src"
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("cno_analysis", "proofs", "examples"):
        shutil.copytree(ROOT / name, src / name, ignore=skip)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-q", "-w", str(tmp_path / "dist"), str(src)], capture_output=True,
                       text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (wheel,) = (tmp_path / "dist").glob("cno_analysis-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    bundled = "cno_analysis/_bundled/"
    for sub in ("proofs", "examples"):
        expected = {f"{bundled}{sub}/{p.relative_to(ROOT / sub).as_posix()}"
                    for p in (ROOT / sub).rglob("*") if p.is_file() and "__pycache__" not in p.parts}
        assert expected and expected <= names, sorted(expected - names)
    schemas = {f"cno_analysis/schemas/{p.name}" for p in (ROOT / "cno_analysis/schemas").glob("*.json")}
    assert len(schemas) == 4 and schemas <= names
    assert {"cno_analysis/py.typed", "cno_analysis/simulate/driver.c"} <= names


def test_resources_find_the_checkout_and_else_the_bundled_copy(monkeypatch, tmp_path):
    from cno_analysis import prove, resources

    assert resources.proofs_dir() == ROOT / "proofs" == prove.proofs_dir()
    assert resources.examples_dir() == ROOT / "examples"
    # an installed package (no pyproject.toml beside it) reads the copy a wheel ships
    monkeypatch.setattr(resources, "_PACKAGE", tmp_path / "site-packages" / "cno_analysis")
    monkeypatch.setattr(resources, "BUNDLED", tmp_path / "site-packages" / "cno_analysis" / "_bundled")
    assert resources.proofs_dir() == resources.BUNDLED / "proofs"
    assert resources.examples_dir() == resources.BUNDLED / "examples"
