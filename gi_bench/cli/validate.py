"""`gi-bench validate`: check a submission folder against the standard format (`gi_bench.benchmark.submission`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from gi_bench.cli.args import PROG, ArgumentParser

HELP = "check a submission folder against the standard format (every problem, exit 2 on any)"
DESCRIPTION = ("Check SUBMISSION_DIR (submission.json + predictions Parquet) against leaderboard_schema/ and, with "
               "--data, against the dataset's queries: schema, dataset version, missing/extra/duplicate rows, "
               "NaN/Inf/negative values, dtypes, hashes. Every problem is reported; exit code 2 on any.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("submission_dir", metavar="SUBMISSION_DIR")
    p.add_argument("--data", metavar="DIR", default=None, help="the dataset folder the predictions are for")


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.submission import print_validation

    return print_validation(args.submission_dir, args.data)


def validate_main(argv: Sequence[str]) -> int:
    """``gi-bench validate ARGV...`` in this process, returning its exit code (2 for a bad command line too)."""
    parser = ArgumentParser(prog=f"{PROG} validate", description=DESCRIPTION)
    add_arguments(parser)
    try:
        args = parser.parse_args(list(argv))
    except SystemExit as exc:  # the parser already printed its message (or --help)
        return int(exc.code or 0)
    return run(args)
