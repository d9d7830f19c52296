"""The `gi_bench.cli` package: one module per command, all of them registered, and a parser that imports nothing
heavy."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

import gi_bench.cli as cli

# The modules of gi_bench/cli/ that are not commands.
NOT_COMMANDS = {"__init__", "__main__", "args", "docs"}
HEAVY = ("torch", "mitsuba", "drjit", "pxr", "numpy", "pyarrow", "matplotlib", "dask", "PIL", "tqdm")


def test_building_the_parser_imports_no_heavy_library():
    code = ("import sys; from gi_bench.cli import build_parser; build_parser(); "
            f"heavy = [m for m in {HEAVY!r} if m in sys.modules]; assert not heavy, heavy")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


def test_every_command_module_is_registered_in_order():
    files = {p.stem for p in Path(cli.__file__).parent.glob("*.py")} - NOT_COMMANDS
    names = [cli.command_name(c) for c in cli.COMMANDS]
    assert sorted(names) == sorted(files), "list every module of gi_bench/cli/ in COMMANDS (gi_bench/cli/__init__.py)"
    assert len(set(names)) == len(names)
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == names


@pytest.mark.parametrize("command", cli.COMMANDS, ids=cli.command_name)
def test_each_command_module_has_the_interface(command):
    assert isinstance(command.HELP, str) and isinstance(command.DESCRIPTION, str)
    assert callable(command.add_arguments) and callable(command.run)
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)  # registers nothing anywhere else: a parser of its own works
    assert parser.format_help()


def test_config_from_args_takes_same_named_fields_and_refuses_unknown_ones():
    from dataclasses import dataclass

    from gi_bench.cli.args import config_from_args

    @dataclass
    class Config:
        out: str
        seed: int = 0
        images: bool = True

    args = argparse.Namespace(out="o", seed=3, no_images=True, command="x", func=None)
    assert config_from_args(Config, args, images=not args.no_images) == Config("o", 3, False)
    with pytest.raises(TypeError, match="no field nope"):
        config_from_args(Config, args, nope=1)
