"""`gi-bench publish`: a copy of a dataset without its ground truth (`gi_bench.dataset.publish`)."""

from __future__ import annotations

import argparse

HELP = "copy a dataset without its ground truth (for hidden test splits)"
DESCRIPTION = ("Copy the dataset DIR to PUBLIC without any ground_truth.parquet; the copy's manifest says the "
               "ground truth is withheld. DIR is checked in full first. Beside the data go a dataset card "
               "(README.md, with the YAML header Hugging Face dataset repositories read: licence CC-BY-4.0, "
               "one config per Parquet table with a data_files glob per split) and Croissant 1.0 metadata "
               "(croissant.json).")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", metavar="DIR", help="a dataset written by gi-bench generate")
    p.add_argument("--out", required=True, metavar="PUBLIC", help="new folder for the public copy")


def run(args: argparse.Namespace) -> int:
    from gi_bench.dataset.card import CARD_NAME, CROISSANT_NAME
    from gi_bench.dataset.publish import publish_dataset

    report = publish_dataset(args.dataset, args.out)
    print(f"published {report.scenes} scenes to {str(report.out)!r}: {report.withheld_files} ground-truth "
          f"files withheld (manifest ground_truth: {report.state}); dataset card {CARD_NAME}, Croissant "
          f"metadata {CROISSANT_NAME}")
    return 0
