"""What a measurement ran on: the CPU's name (stdlib only, so any module may import it at the top)."""

from __future__ import annotations

import os
import platform


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what `platform` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def cpu_description() -> str:
    """``"<model name> (<N> cores)"``."""
    return f"{cpu_name()} ({os.cpu_count() or 1} cores)"
