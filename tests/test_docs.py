"""The documentation inside the repository stays true to the repository.

- README.md is a front page: at most 150 lines, it tells the test command, and it, docs/ and CHANGELOG.md
  carry no issue numbers;
- nothing in README.md, docs/ or gi_bench/ points at documents outside the repository (``../shared``,
  DESIGN.md, BACKGROUND.md, MITSUBA-NOTES.md);
- every relative link of README.md, CHANGELOG.md, docs/*.md and leaderboard_schema/*.md, and every repository
  path the docs quote in backticks, names a file that exists;
- every repository file a string in gi_bench/ names (error messages, docstrings) exists;
- docs/ARCHITECTURE.md names every subpackage of gi_bench, so a new layer cannot arrive undocumented.

Each check is a function that returns the problems it finds; the last test feeds each one a bad case.
"""

from __future__ import annotations

import ast
import glob
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gi_bench"
README = ROOT / "README.md"
DOCS = ROOT / "docs"
ARCHITECTURE = DOCS / "ARCHITECTURE.md"
README_MAX_LINES = 150

# "issue 3", "issues 2 and 3", "Issue #5", "(#6)"; not a link anchor such as README.md#5-checking
ISSUE_NUMBER = re.compile(r"\bissues?\s*#?\d+|(?<![\w/&#])#\d+\b", re.IGNORECASE)
OUTSIDE = re.compile(r"\.\./shared|shared/(DESIGN|BACKGROUND|MITSUBA|external)|DESIGN\.md|BACKGROUND\.md|MITSUBA-NOTES")
MARKDOWN_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
REPO_PATH = re.compile(r"(?<![\w./-])((?:leaderboard_schema|docs|perf|checkpoints)/[\w./-]+\.(?:md|json|py|pt))\b")
QUOTED_PATH = re.compile(r"`((?:gi_bench|tests|perf|leaderboard_schema|checkpoints|docs)/[\w./*-]*)`")
TEXT_SUFFIXES = {".py", ".md", ".json", ".js", ".css", ".txt", ".toml", ".html"}


def front_page_problems(text: str) -> list[str]:
    problems = []
    lines = text.count("\n") + (0 if text.endswith("\n") or not text else 1)
    if lines > README_MAX_LINES:
        problems.append(f"README.md has {lines} lines (at most {README_MAX_LINES}: move the manual into docs/)")
    if "make test" not in text:
        problems.append("README.md no longer tells the test command `make test` (CI runs it through .ci/run)")
    return problems


def issue_number_problems(text: str, name: str) -> list[str]:
    return [f"{name}:{text.count(chr(10), 0, m.start()) + 1}: issue number {m.group(0)!r}"
            for m in ISSUE_NUMBER.finditer(text)]


def outside_reference_problems(text: str, name: str) -> list[str]:
    return [f"{name}:{text.count(chr(10), 0, m.start()) + 1}: refers outside the repository: {m.group(0)!r}"
            for m in OUTSIDE.finditer(text)]


def link_problems(text: str, source: Path, root: Path = ROOT) -> list[str]:
    """Relative Markdown links of `source` whose target is not a file or folder of the repository."""
    problems = []
    for m in MARKDOWN_LINK.finditer(text):
        target = m.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE) or target.startswith("#"):
            continue  # http(s):, mailto:, or an anchor on the same page
        path, _, anchor = target.partition("#")
        resolved = (source.parent / path).resolve()
        inside = resolved == root or root in resolved.parents
        if not inside or not resolved.exists():
            problems.append(f"{source.relative_to(root)}: link to {target!r}, which is not a file of the repository")
        elif anchor and resolved.suffix == ".md" and anchor not in heading_anchors(read(resolved)):
            problems.append(f"{source.relative_to(root)}: link to {target!r}: no such heading in {path}")
    return problems


def heading_anchors(text: str) -> set[str]:
    """The anchors GitHub gives the headings of a Markdown page (lower case, punctuation dropped, spaces -> -)."""
    anchors = set()
    in_code = False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
        elif not in_code and (m := re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)):
            anchors.add(re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-"))
    return anchors


def quoted_path_problems(text: str, source: Path, root: Path = ROOT) -> list[str]:
    """Repository paths quoted in backticks (`gi_bench/render/estimator.py`, `tests/stress/test_fuzz_*.py`)
    that match nothing."""
    problems = []
    for m in QUOTED_PATH.finditer(text):
        quoted = m.group(1).rstrip(".")
        if not glob.glob(str(root / quoted)):
            problems.append(f"{source.relative_to(root)}: names `{quoted}`, which does not exist")
    return problems


def named_file_problems(source: str, name: str, root: Path = ROOT) -> list[str]:
    """Repository files named by the string literals of one Python module that do not exist."""
    problems = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            for m in REPO_PATH.finditer(node.value):
                if not (root / m.group(1)).exists():
                    problems.append(f"{name}:{node.lineno}: names {m.group(1)!r}, which does not exist")
    return problems


def subpackages(package: Path = PACKAGE) -> list[str]:
    """Every folder of the package that holds Python modules, relative to it: ``render``, ``baselines/lte``."""
    found = {p.parent.relative_to(package).as_posix() for p in package.rglob("*.py") if "__pycache__" not in p.parts}
    return sorted(f for f in found if f != ".")


def undocumented_subpackages(text: str, names: list[str]) -> list[str]:
    return [n for n in names if f"{n}/" not in text and f"gi_bench.{n.replace('/', '.')}" not in text]


def markdown_files() -> list[Path]:
    schema_pages = sorted((ROOT / "leaderboard_schema").glob("*.md"))
    return [README, ROOT / "CHANGELOG.md", *sorted(DOCS.glob("*.md")), *schema_pages]


def read(path: Path) -> str:
    return path.read_text(encoding="utf-8")


# --- the checks on the repository -----------------------------------------------------------------


def test_readme_is_a_front_page():
    assert not front_page_problems(read(README)), front_page_problems(read(README))


def test_no_issue_numbers_in_readme_docs_or_changelog():
    problems = []
    for path in [README, ROOT / "CHANGELOG.md", *sorted(DOCS.rglob("*.md"))]:
        if path.exists():
            problems += issue_number_problems(read(path), str(path.relative_to(ROOT)))
    assert not problems, "\n".join(dict.fromkeys(problems))


def test_nothing_refers_outside_the_repository():
    paths = [README, *sorted(p for p in DOCS.rglob("*") if p.is_file()),
             *sorted(p for p in PACKAGE.rglob("*") if p.is_file() and p.suffix in TEXT_SUFFIXES)]
    problems = []
    for path in paths:
        problems += outside_reference_problems(read(path), str(path.relative_to(ROOT)))
    assert not problems, "\n".join(dict.fromkeys(problems))


def test_every_relative_link_points_at_a_file():
    problems = []
    for path in markdown_files():
        if path.exists():
            problems += link_problems(read(path), path)
    assert not problems, "\n".join(dict.fromkeys(problems))


def test_every_path_the_docs_quote_exists():
    problems = []
    for path in [README, *sorted(DOCS.glob("*.md"))]:
        problems += quoted_path_problems(read(path), path)
    assert not problems, "\n".join(dict.fromkeys(problems))


def test_every_file_named_in_gi_bench_exists():
    problems = []
    for path in sorted(PACKAGE.rglob("*.py")):
        problems += named_file_problems(read(path), str(path.relative_to(ROOT)))
    assert not problems, "\n".join(dict.fromkeys(problems))


def test_architecture_names_every_subpackage():
    assert ARCHITECTURE.is_file(), "docs/ARCHITECTURE.md is missing"
    names = subpackages()
    assert {"render", "dataset", "baselines/lte"} <= set(names)  # the listing itself works
    missing = undocumented_subpackages(read(ARCHITECTURE), names)
    assert not missing, f"docs/ARCHITECTURE.md does not name these subpackages of gi_bench: {missing}"


# --- each check can fail --------------------------------------------------------------------------


def test_the_checks_can_fail(tmp_path):
    assert front_page_problems("make test\n" * 151)
    assert front_page_problems("line\n")  # no test command
    assert not front_page_problems("make test\n" * 150)

    for bad in ("Status: issue 3 is done", "issues 2 and 3", "see Issue #5", "fixed (#6)"):
        assert issue_number_problems(bad, "x"), bad
    for good in ("[spec](README.md#5-checking-a-submission)", "13 bugs found", "&#8212;"):
        assert not issue_number_problems(good, "x"), good

    for bad in ("See `../shared/DESIGN.md`", "shared/MITSUBA-NOTES.md", "(BACKGROUND.md)", "MITSUBA-NOTES"):
        assert outside_reference_problems(bad, "x"), bad
    assert not outside_reference_problems("see docs/references.md", "x")

    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "there.md").write_text("x")
    page = tmp_path / "docs" / "README.md"
    assert link_problems("[a](missing.md) [b](there.md) [c](https://example.org) [d](#top)", page, tmp_path) \
        == ["docs/README.md: link to 'missing.md', which is not a file of the repository"]
    assert link_problems("[out](../../elsewhere.md)", page, tmp_path)  # outside the repository
    (tmp_path / "docs" / "there.md").write_text("# Title\n## Known limits: `render`\n```\n# not a heading\n```\n")
    assert heading_anchors((tmp_path / "docs" / "there.md").read_text()) == {"title", "known-limits-render"}
    assert link_problems("[a](there.md#known-limits-render)", page, tmp_path) == []
    assert link_problems("[a](there.md#not-a-heading)", page, tmp_path)

    (tmp_path / "gi_bench").mkdir()
    (tmp_path / "gi_bench" / "a.py").write_text("x")
    assert quoted_path_problems("`gi_bench/a.py` `gi_bench/*.py` `gi_bench/`", page, tmp_path) == []
    assert quoted_path_problems("`gi_bench/b.py`", page, tmp_path)

    (tmp_path / "leaderboard_schema").mkdir()
    (tmp_path / "leaderboard_schema" / "README.md").write_text("x")
    module = ('raise UsageError(f"bad {x}; see leaderboard_schema/predictions.md")\n'
              '"""see leaderboard_schema/README.md"""')
    assert named_file_problems(module, "m.py", tmp_path) == \
        ["m.py:1: names 'leaderboard_schema/predictions.md', which does not exist"]

    pkg = tmp_path / "pkg"
    (pkg / "render").mkdir(parents=True)
    (pkg / "newlayer").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "render" / "__init__.py").write_text("")
    (pkg / "newlayer" / "mod.py").write_text("")  # a namespace package counts too
    assert subpackages(pkg) == ["newlayer", "render"]
    assert undocumented_subpackages("| `render/` |", subpackages(pkg)) == ["newlayer"]
    assert undocumented_subpackages("`render/` and gi_bench.newlayer", subpackages(pkg)) == []
