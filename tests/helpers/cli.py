"""Running the ``gi-bench`` command as a user does: in a subprocess, output captured."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(sys.executable).with_name("gi-bench")
GI = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "gi_bench.cli"]

# `gi-bench render` flags that keep a small scene's references to seconds: few samples and scene points, no views
RENDER_FAST = ["--max-spp", "64", "--scene-points", "500", "--views", "0"]


def gi(*args, timeout=600, **kw) -> subprocess.CompletedProcess:
    """``gi-bench ARGS`` (each str()-ed) in a subprocess, output captured as text; kw go to subprocess.run."""
    return subprocess.run([*GI, *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)
