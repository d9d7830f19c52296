"""The `gi-bench` command line: parse the arguments of a command, build its library config, call one function.

One module per command (its name is the command's), each with ``HELP``, ``DESCRIPTION``, ``add_arguments(parser)``,
``run(args) -> int`` and, where the library takes a config, ``from_args(args)`` (see `gi_bench.cli.args`).
`COMMANDS` lists them in the order of ``gi-bench --help``; importing a module registers nothing.

Kept light at import time (argparse and stdlib-only constants) so that ``gi-bench --help`` starts fast; numpy,
pyarrow, pxr, mitsuba and torch are imported inside ``run``. Every user error is one line on stderr,
``gi-bench: error: <problem>; <fix>``, with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gi_bench import __version__
from gi_bench.cli import (
    demo,
    evaluate,
    export,
    generate,
    inspect,
    leaderboard,
    publish,
    render,
    scaling,
    score,
    stress,
    tradeoff,
    train,
    validate,
)
from gi_bench.cli.args import EXIT_INTERRUPTED, EXIT_USAGE, PROG, ArgumentParser
from gi_bench.errors import GiBenchError

COMMANDS = (generate, demo, publish, inspect, train, export, evaluate, validate, score, leaderboard, tradeoff,
            scaling, stress, render)


def command_name(module) -> str:
    return module.__name__.rpartition(".")[2]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog=PROG,
        description="A dataset and benchmark suite for generalizable global illumination.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    for command in COMMANDS:
        p = sub.add_parser(command_name(command), help=command.HELP, description=command.DESCRIPTION)
        command.add_arguments(p)
        p.set_defaults(func=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # recorded by `train`
    if args.command is None:
        parser.error("no command given (choose generate, demo, render, publish, inspect, train, export, evaluate, "
                     "validate, score, leaderboard, tradeoff, scaling or stress)")
    try:
        return args.func(args)
    except GiBenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `gi-bench inspect X | head`: the reader left, nothing to report
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # disk full, read-only or forbidden output: one line naming the folder and the fix
        message = _os_error_message(exc, getattr(args, "out", None))
        if message is None:
            raise
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # a local worker process killed (OOM killer, kill -9): one line, not a traceback
        from concurrent.futures import BrokenExecutor

        if not isinstance(exc, BrokenExecutor):
            raise
        print(f"{PROG}: error: a worker process died before finishing its task (killed, e.g. by the out-of-memory "
              "killer); rerun the same command to resume (finished work is kept), with fewer --workers if memory "
              "ran out", file=sys.stderr)
        return EXIT_USAGE


def _os_error_message(exc: OSError, out) -> str | None:
    """The one-line message of a full, read-only or forbidden output (`out`: the command's --out), else None."""
    import errno
    from pathlib import Path

    text = str(exc)
    code = exc.errno
    if code is None:  # pyarrow / PIL errors may carry the reason only in their message
        code = next((c for c, words in ((errno.ENOSPC, "No space left"), (errno.EDQUOT, "quota exceeded"),
                                        (errno.EROFS, "Read-only file system"),
                                        (errno.EACCES, "Permission denied")) if words in text), None)
    if code not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM):
        return None
    where = exc.filename or out
    if where is None:
        folder = "the output folder"
    else:
        path = Path(where).absolute()
        while path.name.startswith(".") and path.parent != path:  # scratch names: name their folder
            path = path.parent
        folder = repr(str(path if path.is_dir() else path.parent))
    if code in (errno.ENOSPC, errno.EDQUOT):
        return (f"no space left on the device holding {folder}; free space there (or choose another --out) "
                "and rerun the same command (finished work is kept)")
    if code == errno.EROFS:
        return (f"{folder} is on a read-only file system; remount it read-write or choose another --out, "
                "and rerun the same command")
    return (f"permission denied writing in {folder}; make it writable or choose another --out, and rerun "
            "the same command")


__all__ = ["COMMANDS", "EXIT_INTERRUPTED", "EXIT_USAGE", "PROG", "build_parser", "command_name", "main"]
