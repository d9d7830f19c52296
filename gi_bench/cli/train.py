"""`gi-bench train`: train a baseline model and write a self-describing checkpoint (`gi_bench.baselines.train`)."""

from __future__ import annotations

import argparse
import sys

from gi_bench.cli.args import PROG, config_from_args, count, key_value, number

HELP = "train a baseline model on a dataset and write a self-describing checkpoint"
DESCRIPTION = ("Train MODEL on the train split of DIR (loss on log(1+x), AdamW, warm-up + cosine), score the val "
               "split, and write CKPT (atomically, every --checkpoint-every steps) with a log.csv beside it. Under "
               "torchrun every process trains on its share of the scenes (DDP).")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, metavar="DIR", help="a dataset written by gi-bench generate")
    p.add_argument("--val-data", default=None, metavar="DIR",
                   help="score the val split of this dataset instead of DIR's (e.g. a gi-bench generate --split val "
                        "folder beside a --split train one)")
    p.add_argument("--model", required=True, metavar="NAME", help="lte, renderformer or constant")
    p.add_argument("--preset", default=None, metavar="P", help="model preset (default: the model's default)")
    p.add_argument("--config", dest="model_overrides", action="append", type=key_value, default=[],
                   metavar="KEY=VALUE", help="override one field of the model config (value as JSON); repeatable")
    p.add_argument("--out", required=True, metavar="CKPT", help="checkpoint file to write, e.g. runs/lte/model.pt")
    p.add_argument("--steps", type=count(1, "--steps"), default=1000, metavar="N", help="optimizer steps (1000)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to train (auto)")
    p.add_argument("--resume", action="store_true", help="continue the run saved in CKPT (bit-exact on CPU)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing CKPT and its log")
    p.add_argument("--seed", type=count(0, "--seed"), default=0, metavar="S", help="seed (0)")
    p.add_argument("--val-every", type=count(0, "--val-every"), default=500, metavar="K",
                   help="score the val split every K steps and at the end; 0: never (500)")
    p.add_argument("--val-queries", type=count(1, "--val-queries"), default=65536, metavar="N",
                   help="queries per val scene at most (a fixed subset; 65536)")
    p.add_argument("--scenes-per-step", type=count(1, "--scenes-per-step"), default=3, metavar="S",
                   help="scenes per step over all processes (3)")
    p.add_argument("--queries-per-scene", type=count(1, "--queries-per-scene"), default=8192, metavar="Q",
                   help="query points per scene per step (8192)")
    p.add_argument("--lr", type=number(0.0, exclusive=True), default=2e-4, help="peak learning rate (2e-4)")
    p.add_argument("--min-lr", type=number(0.0), default=1e-6, help="final learning rate (1e-6)")
    p.add_argument("--warmup-steps", type=count(0, "--warmup-steps"), default=None, metavar="N",
                   help="linear warm-up steps (default: 5%% of --steps)")
    p.add_argument("--weight-decay", type=number(0.0), default=0.01, help="AdamW weight decay (0.01)")
    p.add_argument("--grad-clip", type=number(0.0), default=1.0, help="max gradient norm; 0: off (1.0)")
    p.add_argument("--checkpoint-every", type=count(1, "--checkpoint-every"), default=1000, metavar="K",
                   help="write CKPT every K steps (1000)")
    p.add_argument("--log-every", type=count(1, "--log-every"), default=10, metavar="K",
                   help="log.csv row every K steps (10)")
    p.add_argument("--log-csv", default=None, metavar="FILE", help="log path (default: log.csv beside CKPT)")
    p.add_argument("--stop-after", type=count(1, "--stop-after"), default=None, metavar="N",
                   help="stop once N steps are done, leaving a resumable CKPT (for time-limited jobs)")
    p.add_argument("--time-limit-s", type=number(0.0, exclusive=True), default=None, metavar="S",
                   help="stop after the first step that ends past S seconds of this run's wall time, leaving a "
                        "resumable CKPT (for a job with a time slot; resume with --resume)")
    p.add_argument("--num-workers", type=count(0, "--num-workers"), default=0, metavar="W",
                   help="data loader worker processes (0)")
    p.add_argument("--no-amp", action="store_true", help="train in fp32 on CUDA too (default: bf16 autocast)")
    p.add_argument("--include-views", action="store_true",
                   help="also draw training queries from the view raster rows (default: surface queries only)")
    p.add_argument("--augment", default="none", choices=["none", "rigid"],
                   help="training-data augmentation: rigid moves each training scene by a random rotation about +Z "
                        "and mirror (irradiance unchanged; validation never augments) (none)")


def from_args(args: argparse.Namespace):
    import shlex

    from gi_bench.baselines.train import TrainConfig

    argv = getattr(args, "argv", None) or sys.argv[1:]  # `main` records it
    return config_from_args(TrainConfig, args, model_overrides=dict(args.model_overrides),
                            val_queries_per_scene=args.val_queries, amp=not args.no_amp,
                            command=shlex.join([PROG, *argv]))


def run(args: argparse.Namespace) -> int:
    from gi_bench.baselines.train import detect_distributed, train

    config = from_args(args)
    dist_info = detect_distributed()
    result = train(config, dist_info)
    if dist_info.is_main:
        print(result.summary_line())
    return 0
