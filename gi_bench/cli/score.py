"""`gi-bench score`: score a valid submission against a dataset's ground truth (`gi_bench.benchmark.score`)."""

from __future__ import annotations

import argparse

from gi_bench.cli.args import config_from_args

HELP = "score a valid submission against a dataset's ground truth (writes results.json)"
DESCRIPTION = ("Validate SUBMISSION_DIR against DIR, then score it: query metrics on the surface queries and image "
               "metrics on the views, each with the noise floor of the references; per scene and the mean over "
               "scenes. Writes OUT (results.json) and, unless --no-images, per-view PNGs beside it.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("submission_dir", metavar="SUBMISSION_DIR")
    p.add_argument("--data", required=True, metavar="DIR", help="the dataset, with its ground truth")
    p.add_argument("--out", required=True, metavar="RESULTS.json", help="results file to write")
    p.add_argument("--no-images", action="store_true", help="do not write the per-view PNGs")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")


def from_args(args: argparse.Namespace):
    from gi_bench.benchmark.score import ScoreConfig

    return config_from_args(ScoreConfig, args, submission=args.submission_dir, images=not args.no_images)


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.score import score_submission

    report = score_submission(from_args(args))
    print(report.table())
    print(report.summary_line())
    return 0
