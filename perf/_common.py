"""Shared helpers of the perf benchmarks: machine description, peak memory, JSON output."""

from __future__ import annotations

import json
import os
import platform
import resource
import sys


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem_gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return f"{os.cpu_count()} cores, {cpu}, {mem_gib:.0f} GiB RAM, Python {platform.python_version()}"


def peak_rss_mib() -> float:
    """Peak resident set size of this process so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def emit(result: dict) -> None:
    """Print one JSON result line (run_all.py collects these)."""
    print("RESULT " + json.dumps(result, sort_keys=True))
    sys.stdout.flush()


def single_thread() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


# every worker single-threaded, Dr.Jit (Mitsuba) included, as the throughput targets are stated
SINGLE_THREADED_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "GI_BENCH_THREADS_PER_WORKER": "1"}


def time_generate(preset: str, scenes: int, workers: int, executor: str = "local", references: bool = True) -> float:
    """Wall seconds of one whole `gi-bench generate` run into a fresh temporary folder."""
    import subprocess
    import tempfile
    import time
    from pathlib import Path

    exe = Path(sys.executable).with_name("gi-bench")
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(exe), "generate", "--out", str(Path(tmp) / "d"), "--preset", preset, "--num-scenes", str(scenes),
               "--workers", str(workers), "--executor", executor]
        if not references:
            cmd.append("--no-references")
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env={**os.environ, **SINGLE_THREADED_ENV})
        return time.perf_counter() - t0


def add_reference_flags(ap, default_references: bool) -> None:
    ap.add_argument("--references", dest="references", action="store_true", default=default_references,
                    help="render the Mitsuba references too")
    ap.add_argument("--no-references", dest="references", action="store_false",
                    help="time generation without the Mitsuba references")
