"""`gi-bench scaling`: peak memory and time against the number of primitives (`gi_bench.benchmark.scaling`)."""

from __future__ import annotations

import argparse

from gi_bench.benchmark.scaling import DEFAULT_LIMIT_FRACTION, DEFAULT_MODELS, DEFAULT_PRESET, DEFAULT_PRIMITIVES, MODES
from gi_bench.cli.args import config_from_args, positive

HELP = "peak memory and time against number of primitives (fresh process per point; resumable)"
DESCRIPTION = ("Measure each model's peak memory and run time against the number of scene points, each repeat of "
               "each point in a fresh subprocess, under a memory limit: a point over it is marked oom and the "
               "curve's larger sizes are skipped. Writes scaling.csv, scaling_summary.csv, scaling.json and "
               "scaling.png/.svg into DIR; a rerun reuses the points DIR already has.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the table, summary and figure")
    p.add_argument("--models", default=",".join(DEFAULT_MODELS), metavar="M,...",
                   help=f"models, comma-separated (default: {','.join(DEFAULT_MODELS)})")
    p.add_argument("--primitives", default=",".join(f"{n:g}" for n in DEFAULT_PRIMITIVES), metavar="N,...",
                   help="numbers of scene points, e.g. 1e3,4096,1.6e4 (default: 1e3 to 2.56e5, x4 steps)")
    p.add_argument("--queries", type=positive(int, "--queries"), default=8192, metavar="Q",
                   help="query points per call (default: 8192, one training step's worth)")
    p.add_argument("--mode", choices=MODES, default="infer", help="forward pass, or a training step (infer)")
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="where the models run (cpu)")
    p.add_argument("--repeats", type=positive(int, "--repeats"), default=3, metavar="R",
                   help="fresh processes per point; the summary gives median, min and max (3)")
    p.add_argument("--limit-gb", type=positive(float, "--limit-gb"), default=None, metavar="G",
                   help=f"memory limit per point in GiB of process RSS (default: {DEFAULT_LIMIT_FRACTION * 100:.0f}%% "
                        "of the memory available at the start)")
    p.add_argument("--kernels", default=None, metavar="K,...",
                   help="RenderFormer attention kernels, one curve each: math, efficient (default: both)")
    p.add_argument("--threads", type=positive(int, "--threads"), default=1, metavar="T",
                   help="CPU threads per point (default: 1, for comparable timings)")
    p.add_argument("--preset", default=None, metavar="P",
                   help=f"model preset (default: {DEFAULT_PRESET} where the model has it)")
    p.add_argument("--timeout-s", type=positive(float, "--timeout-s"), default=600.0, metavar="S",
                   help="time limit per point; over it the point is an error and larger sizes are skipped (600)")
    p.add_argument("--overwrite", action="store_true", help="discard the points DIR already has and start afresh")


def from_args(args: argparse.Namespace):
    """The checked `ScalingConfig` of the parsed arguments; bad values -> `UsageError`."""
    from gi_bench.benchmark.scaling import ScalingConfig, parse_names, parse_primitives

    config = config_from_args(
        ScalingConfig, args, models=parse_names(args.models, "models"), primitives=parse_primitives(args.primitives),
        limit_bytes=None if args.limit_gb is None else int(args.limit_gb * 2**30),
        kernels=None if args.kernels is None else parse_names(args.kernels, "kernels"))
    config.check()
    return config


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.scaling import run_scaling

    config = from_args(args)
    report = run_scaling(config, progress=lambda line: print(line, flush=True))
    print()
    print(report.table())
    print(f"\nmeasured {report.measured} point(s) in fresh processes, reused {report.reused}; "
          f"memory limit {report.limit_bytes / 2**30:.2f} GiB per point")
    for what in ("csv", "summary", "json", "png", "svg"):
        print(f"{what:>8}: {report.paths[what]}")
    return 0
