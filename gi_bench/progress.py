"""Progress reporting for the long commands (generate, evaluate, train, stress): one family of reporters.

A reporter receives events: `start` (how many items, which were already done), `scene_done` (one item
finished, with its status and time), `step` (one unit of a bar, e.g. a training step), `line` (a message),
`finish` (the run's report: its summary line) and `close`. `Progress` ignores them all (quiet);
`LogProgress` prints plain ``gi-bench: ...`` lines (for logs and pipes); `TqdmProgress` draws a tqdm bar on
stderr (for terminals); `auto_progress` picks one of the two by whether stderr is a terminal.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Protocol, TextIO

PREFIX = "gi-bench: "


class Summarized(Protocol):
    """What `finish` receives: a report with a one-line summary."""

    def summary_line(self) -> str: ...


def _count(skipped: Sequence[str] | int) -> int:
    return skipped if isinstance(skipped, int) else len(skipped)


def bar(done: int, total: int, width: int = 20) -> str:
    """``[#########-----------] 3/7``: `done` of `total` as a text bar (for plain log lines)."""
    filled = round(width * done / max(total, 1))
    return f"[{'#' * filled}{'-' * (width - filled)}] {done}/{total}"


class Progress:
    """Receives progress events; the default does nothing."""

    def start(self, total: int, skipped: Sequence[str] | int = ()) -> None:
        """The run has `total` items; `skipped` (their names, or just their count) were already done."""

    def scene_done(self, sid: str, status: str, wall_s: float, done: int, total: int) -> None:
        """Item `sid` ended with `status` after `wall_s` seconds; `done` of `total` are done now."""

    def step(self, postfix: str | None = None) -> None:
        """One more unit of the bar (e.g. a training step); `postfix`: text shown after it (e.g. the loss)."""

    def line(self, text: str) -> None:
        """A message of its own, e.g. a validation result."""

    def finish(self, report: Summarized) -> None:
        """The run is over: report its summary line."""

    def close(self) -> None:
        """Release the terminal (a bar); safe to call more than once."""


class LogProgress(Progress):
    """Plain lines: one per scene, then a summary (for logs and pipes).

    Lines go to `stream` (default: stderr, looked up when printing) with `prefix` in front.
    """

    def __init__(self, stream: TextIO | None = None, prefix: str = PREFIX) -> None:
        self.stream = stream
        self.prefix = prefix

    def _line(self, text: str) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        print(f"{self.prefix}{text}", file=stream, flush=True)

    def start(self, total, skipped=()):
        if isinstance(skipped, int):
            return
        for k, sid in enumerate(skipped, 1):
            self._line(f"[{k}/{total}] {sid} already complete, skipped")

    def scene_done(self, sid, status, wall_s, done, total):
        self._line(f"[{done}/{total}] {sid} {status} in {wall_s:.2f} s")

    def line(self, text):
        self._line(text)

    def finish(self, report):
        self._line(report.summary_line())


class TqdmProgress(Progress):
    """A tqdm bar on stderr (for terminals), then the summary line; messages are written above the bar."""

    def __init__(self, unit: str = "scene", desc: str | None = "gi-bench generate") -> None:
        self.unit = unit
        self.desc = desc
        self.bar = None

    def start(self, total, skipped=()):
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=_count(skipped), unit=self.unit, file=sys.stderr,
                        desc=self.desc, dynamic_ncols=True)

    def scene_done(self, sid, status, wall_s, done, total):
        if self.bar is not None:
            self.bar.set_postfix_str(sid, refresh=False)
            self.bar.update(1)

    def step(self, postfix=None):
        if self.bar is not None:
            self.bar.update(1)
            if postfix is not None:
                self.bar.set_postfix_str(postfix)

    def line(self, text):
        if self.bar is not None:
            self.bar.write(f"{PREFIX}{text}", file=sys.stderr)
        else:
            print(f"{PREFIX}{text}", file=sys.stderr, flush=True)

    def finish(self, report):
        self.close()
        print(f"{PREFIX}{report.summary_line()}", file=sys.stderr, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def auto_progress(tty: bool | None = None, unit: str = "scene", desc: str | None = "gi-bench generate") -> Progress:
    """A tqdm bar (of `unit`, titled `desc`) when `tty` (default: whether stderr is a terminal), plain log lines
    otherwise."""
    if tty is None:
        try:
            tty = sys.stderr.isatty()
        except (AttributeError, ValueError):
            tty = False
    return TqdmProgress(unit, desc) if tty else LogProgress()
