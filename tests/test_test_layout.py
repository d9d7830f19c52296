"""The tests' own layout: no test file imports another, and what test files share lives in tests/helpers/.

Every .py file under tests/ is parsed (imports inside functions count) and its imports are resolved the way pytest
imports them here: tests/ is on sys.path (it has no __init__.py, its folders do), so tests/dataset/test_io.py is the
module ``dataset.test_io`` and tests/helpers/datasets.py is ``helpers.datasets``.
"""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent
HELPERS = "helpers"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def local_imports(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, dotted name) of every import in `path` of something under `root`: ``from a.b import c`` gives
    ``a.b.c`` (c may be a module or a name in a.b); relative imports are resolved against `path`'s package."""
    local = {p.stem if p.is_file() else p.name for p in root.iterdir()
             if (p.is_file() and p.suffix == ".py") or (p / "__init__.py").is_file()}
    name = module_name(path, root)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: max(len(package) - node.level + 1, 0)] + ([node.module] if node.module else [])
            else:
                base = [node.module]
            targets = [".".join([*base, a.name]) for a in node.names]
        else:
            continue
        relative = isinstance(node, ast.ImportFrom) and node.level > 0
        out += [(node.lineno, t) for t in targets if relative or t.split(".")[0] in local]
    return out


def imports_of_test_modules(root: Path) -> list[str]:
    """'file:line imports name' for every import under `root` of a test module (a name part starting with test_)."""
    return [f"{path.relative_to(root)}:{line} imports {target}"
            for path in sorted(root.rglob("*.py")) for line, target in local_imports(path, root)
            if any(part.startswith("test_") for part in target.split("."))]


def imports_outside_helpers(root: Path) -> list[str]:
    """'file:line imports name' for every import under `root` of test code that is not in the helpers package."""
    return [f"{path.relative_to(root)}:{line} imports {target}"
            for path in sorted(root.rglob("*.py")) for line, target in local_imports(path, root)
            if target.split(".")[0] != HELPERS]


def test_no_test_file_imports_another():
    bad = imports_of_test_modules(TESTS)
    assert not bad, "test files import test modules (move what they share to tests/helpers/):\n" + "\n".join(bad)


def test_shared_test_code_lives_in_the_helpers_package():
    bad = imports_outside_helpers(TESTS)
    assert not bad, "tests import test code from outside tests/helpers/ (move it there):\n" + "\n".join(bad)
    assert (TESTS / HELPERS / "__init__.py").is_file() and not list((TESTS / HELPERS).glob("test_*.py"))


def test_the_checks_see_every_kind_of_import(tmp_path):
    files = {
        "conftest.py": "def f():\n    from dataset.test_io import x\n",  # inside a function too
        "test_top.py": "import render.test_views\nimport numpy\nfrom gi_bench.cli import main\n",
        "dataset/__init__.py": "",
        "dataset/test_io.py": "from .test_other import y\nfrom . import test_other\nfrom .helpers import z\n",
        "dataset/test_other.py": "from helpers.datasets import tiny_dataset\nfrom ..helpers import cli\n",
        "dataset/helpers.py": "",
        "render/__init__.py": "",
        "render/test_views.py": "from helpers import scenes\n",
        "helpers/__init__.py": "",
        "helpers/datasets.py": "from .cli import GI\n",
        "helpers/cli.py": "",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert imports_of_test_modules(tmp_path) == [
        "conftest.py:2 imports dataset.test_io.x",
        "dataset/test_io.py:1 imports dataset.test_other.y",
        "dataset/test_io.py:2 imports dataset.test_other",
        "test_top.py:1 imports render.test_views",
    ]
    assert imports_outside_helpers(tmp_path) == [
        "conftest.py:2 imports dataset.test_io.x",
        "dataset/test_io.py:1 imports dataset.test_other.y",
        "dataset/test_io.py:2 imports dataset.test_other",
        "dataset/test_io.py:3 imports dataset.helpers.z",
        "test_top.py:1 imports render.test_views",
    ]
