"""`gi-bench leaderboard`: a static leaderboard page of results files (`gi_bench.benchmark.leaderboard`)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "build a static leaderboard page (sortable table, plots, per-scene drill-down)"
DESCRIPTION = ("Build SITE_DIR/index.html from results.json files (gi-bench score) of one dataset and split: a "
               "sortable table of every metric with its noise floor, time per scene and per megapixel, peak memory, "
               "hardware and parameters; the trade-off and scaling plots; per-scene drill-down with "
               "reference/prediction/error images. Opens from disk, no server or network needed.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("results", nargs="+", metavar="RESULTS.json", help="results files written by gi-bench score")
    p.add_argument("--out", required=True, metavar="SITE_DIR", help="folder to write the site into")
    p.add_argument("--tradeoff", default=None, metavar="DIR", help="the --out folder of gi-bench tradeoff")
    p.add_argument("--scaling", default=None, metavar="DIR", help="the --out folder of gi-bench scaling")
    p.add_argument("--stress", default=None, metavar="DIR", help="the --out folder of gi-bench stress")
    p.add_argument("--overwrite", action="store_true", help="replace SITE_DIR if it is a previous leaderboard")


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.leaderboard import build_leaderboard

    report = build_leaderboard(
        [Path(p) for p in args.results], Path(args.out),
        tradeoff=Path(args.tradeoff) if args.tradeoff else None,
        scaling=Path(args.scaling) if args.scaling else None,
        overwrite=args.overwrite, stress=Path(args.stress) if args.stress else None,
    )
    print(report.summary_line())
    return 0
