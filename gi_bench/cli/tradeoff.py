"""`gi-bench tradeoff`: run time against error, path tracing against models (`gi_bench.benchmark.tradeoff`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gi_bench.benchmark.tradeoff import PIXEL_SAMPLING
from gi_bench.cli.args import config_from_args

HELP = "run time against error: path tracing at 1, 2, 4, ... spp against models"
DESCRIPTION = ("Time against error on the views of a split: Mitsuba path tracing at spp 1, 2, 4, ... up to the "
               "reference's budget, and each submission's inference. Writes tradeoff_views.csv, tradeoff.csv, "
               "tradeoff.json and tradeoff.png into --out.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("submissions", nargs="*", type=Path, metavar="SUBMISSION_DIR",
                   help="submission folders made by gi-bench evaluate (optional)")
    p.add_argument("--data", required=True, type=Path, help="dataset folder (gi-bench generate)")
    p.add_argument("--split", default="val", help="split whose views are used (default: val)")
    p.add_argument("--out", required=True, type=Path, help="folder to write")
    p.add_argument("--max-spp", type=int, default=None,
                   help="largest spp (default: the reference's mean spp per pixel, rounded up to a power of 2)")
    p.add_argument("--repeats", type=int, default=1, help="renders per setting; the median time is kept")
    p.add_argument("--seed", type=int, default=0, help="seed of the path tracer's samplers")
    p.add_argument("--pt-pixels", choices=PIXEL_SAMPLING, default="centre", dest="pixel_sampling",
                   help="camera samples through the pixel centre (default, as the reference) or box-filtered "
                        "over the pixel (mi.render)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out written by this command")


def from_args(args: argparse.Namespace):
    from gi_bench.benchmark.tradeoff import TradeoffConfig

    return config_from_args(TradeoffConfig, args, submissions=tuple(args.submissions))


def run(args: argparse.Namespace) -> int:
    """Run, print the table and where the files are."""
    from gi_bench.benchmark.tradeoff import JSON_NAME, PNG_NAME, TABLE_CSV, VIEWS_CSV, run_tradeoff

    report = run_tradeoff(from_args(args))
    print(report.table)
    print(f"wrote {report.out / TABLE_CSV}, {VIEWS_CSV}, {JSON_NAME}, {PNG_NAME}")
    return 0
