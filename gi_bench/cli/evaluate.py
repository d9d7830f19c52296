"""`gi-bench evaluate`: run a model on a split, time it, write and score its submission (`gi_bench.benchmark`)."""

from __future__ import annotations

import argparse

from gi_bench.cli.args import config_from_args, count, number

HELP = "run a model on a split: time it, measure its memory, write and score a submission"
DESCRIPTION = ("Run MODEL (a gi-bench checkpoint, a torch.export .pt2 or TorchScript file with the standard "
               "signature, or the built-in anchors 'constant' and 'oracle') on every scene of the split of DIR. Per "
               "scene: encoder and decoder wall time (queries decoded in chunks, each view on its own), peak memory, "
               "device. Writes SUBMISSION_DIR/predictions.parquet + submission.json in the standard format and, when "
               "the split has ground truth, results.json with a table. Resumable per scene.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL", help="model file, or 'constant' / 'oracle'")
    p.add_argument("--data", required=True, metavar="DIR", help="a dataset written by gi-bench generate")
    p.add_argument("--split", default="val", choices=["train", "val", "test"], help="split to run (default: val)")
    p.add_argument("--out", required=True, metavar="SUBMISSION_DIR", help="folder for the submission (new or empty)")
    p.add_argument("--device", default="cpu", metavar="cpu|cuda", help="where to run the model (default: cpu)")
    p.add_argument("--name", default=None, help="method name on the leaderboard (default: the model's)")
    p.add_argument("--version", dest="model_version", default=None, help="model version (default: file sha256 prefix)")
    p.add_argument("--batch-queries", type=count(1, "--batch-queries"), default=65536, metavar="K",
                   help="queries decoded per call (default: 65536)")
    p.add_argument("--constant-value", type=number(0.0), default=1.0, metavar="E",
                   help="irradiance of the built-in constant model, W/m^2 (default: 1)")
    p.add_argument("--no-score", action="store_true", help="write the submission only, even when there is ground truth")
    p.add_argument("--no-images", action="store_true", help="score without writing the per-view PNGs")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier evaluation in SUBMISSION_DIR")


def from_args(args: argparse.Namespace):
    from gi_bench.benchmark.evaluate import EvaluateConfig

    return config_from_args(EvaluateConfig, args, version=args.model_version, score=not args.no_score,
                            images=not args.no_images)


def run(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.evaluate import run_evaluate

    report = run_evaluate(from_args(args))
    if report.table:
        print(report.table)
    print(report.summary_line())
    return 0
