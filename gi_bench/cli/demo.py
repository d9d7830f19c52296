"""`gi-bench demo`: the whole journey on the tiny preset (`gi_bench.benchmark.journey`)."""

from __future__ import annotations

import argparse

from gi_bench.cli.args import count
from gi_bench.pipeline.executors import EXECUTORS

HELP = "the whole journey on the tiny preset: generate, evaluate, score, trade-off, scaling, leaderboard"
DESCRIPTION = ("Generate the 'tiny' preset with references into DIR/dataset, evaluate the two shipped checkpoints "
               "and the constant anchor on its test split (DIR/submissions), score them, run the path-tracing "
               "trade-off (DIR/tradeoff) and a small memory-scaling sweep (DIR/scaling), build the leaderboard page "
               "(DIR/site/index.html) and print where it is. Each step resumes.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="folder for everything the demo writes")
    p.add_argument("--workers", type=count(1, "--workers"), default=1, metavar="W",
                   help="worker processes for generating the dataset (default: 1)")
    p.add_argument("--executor", default="local", choices=list(EXECUTORS), help="dataset task backend (local)")
    p.add_argument("--dask-address", default=None, metavar="tcp://HOST:PORT",
                   help="with --executor dask: a running Dask scheduler")
    p.add_argument("--overwrite", action="store_true", help="redo every step instead of resuming")


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.journey import run_demo

    report = run_demo(args.out, workers=args.workers, overwrite=args.overwrite, executor=args.executor,
                      dask_address=args.dask_address)
    print(report.text())
    return 0
