"""`gi-bench generate`: a dataset of procedural indoor scenes (`gi_bench.pipeline.generate`)."""

from __future__ import annotations

import argparse

from gi_bench.cli.args import add_render_device_arg, config_from_args, count, split_setting
from gi_bench.pipeline.executors import EXECUTORS

HELP = "generate a dataset of procedural indoor scenes (resumable)"
DESCRIPTION = ("Generate scenes, scene points and query points into DIR. Reruns resume: complete scenes are kept, "
               "incomplete ones redone.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="dataset folder to write (created if needed)")
    p.add_argument("--preset", default="tiny", metavar="P",
                   help="named preset, e.g. tiny or small (default: tiny)")
    p.add_argument("--num-scenes", type=count(1, "--num-scenes"), default=None, metavar="N",
                   help="number of scenes (default: the preset's; with --split, the first N of that split)")
    p.add_argument("--split", default=None, metavar="SPLIT",
                   help="make only this split's scenes (train, val or test), byte-identical to the same "
                        "scenes of a full run, e.g. --preset v1 --split test")
    p.add_argument("--seed", type=count(0, "--seed"), default=0, metavar="S",
                   help="dataset seed (default: 0)")
    p.add_argument("--workers", type=count(1, "--workers"), default=1, metavar="W",
                   help="worker processes, each single-threaded (default: 1)")
    p.add_argument("--executor", default="local", choices=list(EXECUTORS),
                   help="task backend (default: local); dask runs one Dask task per scene on a local "
                        "cluster of W single-threaded processes, or on --dask-address")
    p.add_argument("--dask-address", default=None, metavar="tcp://HOST:PORT",
                   help="with --executor dask: use the running Dask scheduler at this address (its "
                        "workers must see DIR; --workers is then unused) instead of a local cluster")
    p.add_argument("--split-setting", dest="split_settings", action="append", type=split_setting, default=[],
                   metavar="SPLIT.FIELD=VALUE",
                   help="override one reference setting of one split, e.g. train.target_rel_error=0.02 or "
                        "val.query_points=4096 (fields: target_rel_error, min_spp, max_spp, query_points, views, "
                        "view_width, view_height, view_pt_spp); repeatable; recorded in the dataset")
    p.add_argument("--no-references", action="store_true",
                   help="skip the Mitsuba ground truth (ground_truth.parquet) of the query points")
    add_render_device_arg(p)
    p.add_argument("--overwrite", action="store_true",
                   help="regenerate every scene, replacing a gi-bench dataset of another preset or "
                        "seed in DIR (other files are never replaced)")


def from_args(args: argparse.Namespace):
    from gi_bench.pipeline.generate import GenerateConfig

    overrides: dict[str, dict] = {}
    for split, name, value in args.split_settings:
        overrides.setdefault(split, {})[name] = value
    return config_from_args(GenerateConfig, args, references=not args.no_references, split_settings=overrides)


def run(args: argparse.Namespace) -> int:
    from gi_bench.pipeline.generate import generate_dataset

    generate_dataset(from_args(args))
    return 0
