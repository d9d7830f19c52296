"""The package's imports point one way: down the layers of docs/ARCHITECTURE.md, with no cycle anywhere.

Every module of gi_bench is parsed (imports inside functions count: a lazy import is still a dependency), and
three rules are checked: no two files import each other directly or round a loop; no two units (a subpackage,
or a top-level module) do either; and every import between units goes to a lower layer.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gi_bench"

# Bottom to top. A unit may import units of lower layers only (and itself); units of one layer are siblings
# that never import each other. Keep in step with the table in docs/ARCHITECTURE.md.
LAYERS: list[set[str]] = [
    {"gi_bench", "gi_bench.errors", "gi_bench.files", "gi_bench.timestamps", "gi_bench.progress",
     "gi_bench.machine", "gi_bench.scene", "gi_bench.values"},
    {"gi_bench.generators", "gi_bench.usd", "gi_bench.meshfiles", "gi_bench.points", "gi_bench.metrics"},
    {"gi_bench.render", "gi_bench.dataset"},
    {"gi_bench.pipeline"},
    {"gi_bench.baselines"},
    {"gi_bench.benchmark"},
    {"gi_bench.cli"},
]
# Inside the bottom layer, small helpers import each other (files -> errors); cycles are still refused.
CORE = LAYERS[0]


def module_files() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(modules: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """{module: the gi_bench modules it imports anywhere in its body}."""
    modules = module_files() if modules is None else modules
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = ".".join(package[: len(package) - node.level + 1] + ([node.module] if node.module else [])) \
                    if node.level else (node.module or "")
                # `from pkg import mod` names a module; `from mod import func` names its module
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            for target in names:
                if target == "gi_bench" or target.startswith("gi_bench."):
                    resolved = _resolve(target, modules)
                    if resolved and resolved != name:
                        targets.add(resolved)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def unit_of(module: str) -> str:
    """The subpackage (``gi_bench.render``) or top-level module (``gi_bench.points``) a module belongs to."""
    return ".".join(module.split(".")[:2])


def layer_of(unit: str) -> int:
    for k, layer in enumerate(LAYERS):
        if unit in layer:
            return k
    raise KeyError(unit)


def test_every_unit_has_a_layer():
    units = {unit_of(m) for m in module_files()}
    missing = sorted(u for u in units if not any(u in layer for layer in LAYERS))
    assert not missing, f"add these to LAYERS here and to docs/ARCHITECTURE.md: {missing}"


def test_no_two_files_import_each_other():
    found = cycles(import_graph())
    assert not found, "import cycles between files: " + "; ".join(" <-> ".join(c) for c in found)


def test_no_two_units_import_each_other():
    units: dict[str, set[str]] = {}
    for source, targets in import_graph().items():
        for target in targets:
            if unit_of(source) != unit_of(target):
                units.setdefault(unit_of(source), set()).add(unit_of(target))
    found = cycles(units)
    assert not found, "import cycles between subpackages: " + "; ".join(" <-> ".join(c) for c in found)


def test_imports_point_down_the_layers():
    wrong = []
    for source, targets in import_graph().items():
        for target in targets:
            a, b = unit_of(source), unit_of(target)
            if a == b or (a in CORE and b in CORE):
                continue
            if layer_of(b) >= layer_of(a):
                wrong.append(f"{source} imports {target} (layer {layer_of(a)} -> {layer_of(b)})")
    assert not wrong, "imports that do not point down the layers:\n" + "\n".join(sorted(wrong))


def test_the_checks_can_fail(tmp_path):
    """The graph sees lazy and relative imports, and a loop or an upward import is reported."""
    pkg = tmp_path / "gi_bench"
    (pkg / "render").mkdir(parents=True)
    (pkg / "dataset").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "render" / "__init__.py").write_text("")
    (pkg / "dataset" / "__init__.py").write_text("")
    (pkg / "render" / "a.py").write_text("def f():\n    from gi_bench.dataset import b\n")
    (pkg / "dataset" / "b.py").write_text("from ..render.a import f\n")
    modules = {
        "gi_bench": pkg / "__init__.py", "gi_bench.render": pkg / "render" / "__init__.py",
        "gi_bench.dataset": pkg / "dataset" / "__init__.py",
        "gi_bench.render.a": pkg / "render" / "a.py", "gi_bench.dataset.b": pkg / "dataset" / "b.py",
    }
    graph = import_graph(modules)
    assert graph["gi_bench.render.a"] == {"gi_bench.dataset.b"}
    assert graph["gi_bench.dataset.b"] == {"gi_bench.render.a"}
    assert cycles(graph) == [["gi_bench.dataset.b", "gi_bench.render.a"]]
    with pytest.raises(KeyError):
        layer_of("gi_bench.nowhere")
