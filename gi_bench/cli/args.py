"""What the command modules share: the parser class, the argument types, `--render-device`, `config_from_args`.

Stdlib only (and the stdlib-only constants of the modules it names), so building the parser stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any, Protocol

from gi_bench.render.backend import RENDER_DEVICES

PROG = "gi-bench"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

# Set by the parser or by `main`, never fields of a library config.
_BOOKKEEPING = frozenset({"command", "func", "argv"})


class Command(Protocol):
    """A command module of `gi_bench.cli` (its name is the command's): the texts of its help, its arguments and
    what it runs. A module whose library function takes a config also has ``from_args(args) -> Config``."""

    HELP: str
    DESCRIPTION: str

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad command line as one line plus a hint (exit 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{PROG}: error: {message}; run '{self.prog} --help' for usage\n")


def config_from_args(cls: type, args: argparse.Namespace, **derived: Any):
    """``cls(...)`` of parsed arguments: each field of the dataclass `cls` from the argument of the same name, and
    `derived` for the fields whose option has another name or needs converting (a name that is not a field of
    `cls` is a TypeError). The one way every command builds its library config."""
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(derived) - names)
    if unknown:
        raise TypeError(f"{cls.__name__} has no field {', '.join(unknown)}")
    given = {k: v for k, v in vars(args).items() if k in names and k not in _BOOKKEEPING}
    return cls(**{**given, **derived})


# --- argument types --------------------------------------------------------------------------


def count(min_value: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < min_value:
            raise argparse.ArgumentTypeError(f"must be at least {min_value}, got {value}")
        return value

    return parse


def number(min_value: float, exclusive: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if value != value or value in (float("inf"), float("-inf")) or value < min_value or \
                (exclusive and value == min_value):
            raise argparse.ArgumentTypeError(f"must be {'>' if exclusive else '>='} {min_value}, got {text}")
        return value

    return parse


def positive(cast, what: str):
    """An int or finite float > 0; the error names the option (``what``)."""
    import math

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not value > 0 or (cast is float and not math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"{what} must be > 0, got {text!r}")
        return value

    return parse


def fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {text}")
    return value


def resolution(text: str) -> tuple[int, int]:
    try:
        w, _, h = text.strip().lower().partition("x")
        if not (w.strip().isdigit() and h.strip().isdigit()):
            raise ValueError
        width, height = int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 256x256, got {text!r}") from None
    if not (1 <= width <= 8192 and 1 <= height <= 8192):
        raise argparse.ArgumentTypeError(f"width and height must be in [1, 8192], got {text!r}")
    return width, height


def key_value(text: str) -> tuple[str, object]:
    import json

    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(raw)
    except ValueError:
        return key, raw


def split_setting(text: str) -> tuple[str, str, object]:
    """SPLIT.FIELD=VALUE (value as JSON, e.g. train.max_spp=128) as (split, field, value)."""
    import json

    key, sep, raw = text.partition("=")
    split, dot, name = key.partition(".")
    if not sep or not dot or not split or not name or not raw:
        raise argparse.ArgumentTypeError(f"expected SPLIT.FIELD=VALUE such as train.max_spp=128, got {text!r}")
    try:
        value = json.loads(raw)
    except ValueError:
        raise argparse.ArgumentTypeError(f"the value of {key} must be a number, got {raw!r}") from None
    return split, name, value


# --- an argument of several commands (generate and render) -------------------------------


# gi_bench.usd's DEFAULT_SUBDIVISION_LEVEL and MAX_SUBDIVISION_LEVEL, written out so that --help imports no library
# (a test keeps them equal)
SUBDIVISION_LEVEL_HELP = ("refine USD subdivision surfaces (subdivisionScheme catmullClark, loop or bilinear) N times "
                          "before triangulating them, each level 4x the faces (default: 2; 0: read the control cages; "
                          "at most 6)")


def add_subdivision_level_arg(p: argparse.ArgumentParser) -> None:
    """``--subdivision-level N`` (render, inspect); None when not given: the reader's default."""
    p.add_argument("--subdivision-level", type=count(0, "--subdivision-level"), default=None, metavar="N",
                   help=SUBDIVISION_LEVEL_HELP)


def add_render_device_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--render-device", default="auto", choices=RENDER_DEVICES,
                   help="Mitsuba variant of the references: auto (cuda_ad_rgb when a CUDA GPU is usable, else "
                        "llvm_ad_rgb), cpu (llvm_ad_rgb) or cuda (fail without a GPU); default: auto")
