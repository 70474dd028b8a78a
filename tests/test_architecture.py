"""The import graph is the architecture (docs/architecture.md): layers only import downwards,
and no module imports itself back through others.

Every ``import`` counts, those inside functions too, and so does ``importlib.import_module``
of a literal toolkit name: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "cno_analysis"

#: The layers, lowest first. A module may import its own unit and units of lower layers only.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "_blas", "interrupt", "jsonio", "fileio"),
    ("status", "progress", "outdir", "resources", "schemas", "params"),
    ("model",),
    ("certify", "pair", "audit", "simulate"),
    ("formation", "tracking"),
    ("closed_loop",),
    ("scenario",),
    ("safety",),
    ("check",),
    ("sweep", "repair", "prove", "testing"),
    ("report",),
    ("entry",),
)

#: The entry points: the command line and the package index (which imports lazily whatever it
#: lists); one unit.
ENTRY = {"cli", "_entry", "__main__", "__init__"}
RANK = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}

#: Imports allowed across units of one layer: (importer, imported).
SAME_LAYER = {("errors", "interrupt"), ("status", "errors"), ("progress", "interrupt"),
              ("outdir", "errors"), ("params", "errors"), ("schemas", "errors"),
              ("formation", "pair"), ("tracking", "certify")}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _target(name: str) -> str | None:
    """The toolkit module an imported dotted name lives in (None: not the toolkit's)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(module: str, path: Path) -> set[str]:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                     for a in node.names]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and node.args[0].value.startswith("cno_analysis")):
            names = [node.args[0].value]
        for name in names:
            target = _target(name)
            if target is not None and target != module:
                found.add(target)
    return found


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _unit(module: str) -> str:
    parts = module.split(".")
    unit = parts[1] if len(parts) > 1 else "__init__"
    return "entry" if unit in ENTRY else unit


def test_every_unit_has_a_layer():
    missing = sorted({_unit(m) for m in MODULES} - set(RANK))
    assert not missing, f"units without a layer in LAYERS (add them, lowest fitting): {missing}"


def test_imports_only_run_down_the_layers():
    upward = []
    for module, targets in GRAPH.items():
        a = _unit(module)
        for target in targets:
            b = _unit(target)
            if a == b or RANK[b] < RANK[a] or (a, b) in SAME_LAYER:
                continue
            upward.append(f"{module} -> {target}")
    assert not upward, "imports that run up or sideways:\n" + "\n".join(sorted(upward))


def test_the_import_graph_has_no_circle():
    # Tarjan's strongly connected components; a package's __init__ importing its own
    # submodules is the package's index, not a circle, when no submodule imports it back.
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(
    p.relative_to(PACKAGE)))
def test_modules_and_functions_stay_short(path):
    text = path.read_text(encoding="utf-8")
    assert text.count("\n") <= 600, f"{path.name}: over 600 lines"
    long = [f"{n.name} ({n.end_lineno - n.lineno + 1} lines)"
            for n in ast.walk(ast.parse(text))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            and n.end_lineno - n.lineno + 1 > 80]
    assert not long, f"{path.name}: functions over 80 lines: {long}"


def test_every_interface_citation_resolves():
    """The interface is docs/interface.md; a clone has no other contract file to cite."""
    root = PACKAGE.parent
    assert (root / "docs" / "interface.md").is_file()
    cited = [p.relative_to(root).as_posix()
             for pattern in ("cno_analysis/**/*.py", "tests/*.py", "docs/*.md", "proofs/*",
                             "examples/*", "README.md")
             for p in root.glob(pattern)
             if p.is_file() and "CONTRACT" + ".md" in p.read_text(encoding="utf-8", errors="replace")]
    assert not cited, cited


def _comment_blocks(path: Path):
    """(first line, length) of each run of consecutive ``#`` comment lines."""
    run = []
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines() + [""], 1):
        if line.strip().startswith("#"):
            run.append(i)
        else:
            if run:
                yield run[0], len(run)
            run = []


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_comments_stay_short(path):
    """Comments say why in a line or three; measurements and history live in docs/ and git log."""
    long = [f"line {first} ({n} lines)" for first, n in _comment_blocks(path) if n >= 4]
    assert not long, f"{path.name}: comment blocks of 4+ lines: {long}"
