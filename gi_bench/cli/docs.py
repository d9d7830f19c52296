"""docs/cli.md from the parser: every command's usage and options, as argparse prints them.

    python -m gi_bench.cli.docs > docs/cli.md     (or: make docs)

The help is formatted at a fixed width, so the page depends only on the parser (and on the Python version, whose
argparse formats it); tests/test_cli_docs.py fails when docs/cli.md and this output differ.
"""

from __future__ import annotations

import argparse
import functools
import sys

from gi_bench.cli import COMMANDS, PROG, build_parser, command_name

WIDTH = 100
REGENERATE = "make docs (or: python -m gi_bench.cli.docs > docs/cli.md)"


def python_version() -> str:
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def _help(parser: argparse.ArgumentParser) -> str:
    parser.formatter_class = functools.partial(argparse.HelpFormatter, width=WIDTH)
    return parser.format_help().rstrip("\n")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def render_cli_markdown() -> str:
    """The text of docs/cli.md."""
    parser = build_parser()
    commands = _subparsers(parser)
    lines = [
        f"<!-- Generated from the parser with Python {python_version()}; do not edit. Regenerate: {REGENERATE} -->",
        "",
        f"# The `{PROG}` command line",
        "",
        f"A bad command line or input exits with code 2 and one line on stderr, `{PROG}: error: <problem>; <fix>`. "
        f"`{PROG} COMMAND --help` prints the section of one command.",
        "",
        *(f"- [`{PROG} {command_name(c)}`](#{PROG}-{command_name(c)}): {c.HELP}" for c in COMMANDS),
        "",
        f"## `{PROG}`",
        "",
        "```text",
        _help(parser),
        "```",
    ]
    for name, sub in commands.items():
        lines += ["", f"## `{PROG} {name}`", "", "```text", _help(sub), "```"]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(render_cli_markdown())
