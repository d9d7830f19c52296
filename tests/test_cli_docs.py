"""docs/cli.md is what the parser prints: regenerate it when a command or an option changes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gi_bench.cli.docs import REGENERATE, python_version, render_cli_markdown

CLI_MD = Path(__file__).resolve().parents[1] / "docs" / "cli.md"


def test_docs_cli_md_matches_the_parser():
    assert CLI_MD.is_file(), f"docs/cli.md is missing; write it: {REGENERATE}"
    text = CLI_MD.read_text(encoding="utf-8")
    made_with = re.search(r"with Python (\d+\.\d+)", text)
    if made_with and made_with.group(1) != python_version():
        pytest.skip(f"docs/cli.md was generated with Python {made_with.group(1)}, whose argparse formats help "
                    f"differently from {python_version()}'s")
    assert text == render_cli_markdown(), f"docs/cli.md is out of date with the parser; regenerate it: {REGENERATE}"
