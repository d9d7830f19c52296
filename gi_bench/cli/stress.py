"""`gi-bench stress`: the numerical-stability stress suite (`gi_bench.benchmark.stress`)."""

from __future__ import annotations

import argparse
import sys

from gi_bench.benchmark.stress.suite import PROFILES
from gi_bench.cli.args import config_from_args

HELP = "the numerical-stability stress suite: references, models and metrics at the edges"
DESCRIPTION = ("Run every stress axis (light intensity over 10 decades, far-away and rescaled scenes, degenerate "
               "geometry, extreme materials and lights, model numerics, metric edge cases) through the references, "
               "the given models and the metrics; write stress.json, stress.md and stress.html into DIR. Exit 1 "
               "when a check fails (documented limitations are reported as known).")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", dest="models", action="append", default=[], metavar="MODEL",
                   help="a gi-bench checkpoint to stress (repeatable; default: the shipped ones when present)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the report")
    p.add_argument("--profile", default="quick", choices=PROFILES, help="quick (minutes) or full (default: quick)")
    p.add_argument("--axis", dest="axes", action="append", default=None, metavar="NAME",
                   help="run only this axis (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random draw (default: 0)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier report in DIR")


def from_args(args: argparse.Namespace):
    from gi_bench.benchmark.stress.suite import StressConfig, default_models

    return config_from_args(StressConfig, args, models=tuple(args.models or default_models()),
                            axes=tuple(args.axes) if args.axes else None)


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.stress.report import text_table
    from gi_bench.benchmark.stress.suite import run_stress
    from gi_bench.progress import LogProgress

    report = run_stress(from_args(args))
    out = LogProgress(sys.stdout, prefix="")  # the result, on stdout: the table, then the summary line
    out.line(text_table(report.checks))
    out.finish(report)
    return 1 if report.failed else 0
