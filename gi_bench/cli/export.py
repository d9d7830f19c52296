"""`gi-bench export`: a checkpoint as a standalone torch.export or TorchScript program (`gi_bench.baselines.export`)."""

from __future__ import annotations

import argparse

HELP = "export a checkpoint as a standalone torch.export (or TorchScript) program"
DESCRIPTION = ("Write the model of CKPT as a program with the signature (scene_points [N,12], query_points [M,9]) "
               "-> [M,3], N and M dynamic: torch.export when it works, else TorchScript tracing (recorded in the "
               "file). The file is verified against the checkpoint before it appears.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoint", metavar="CKPT", help="a checkpoint written by gi-bench train")
    p.add_argument("--out", required=True, metavar="FILE", help="program file to write, e.g. model.pt2")
    p.add_argument("--method", default="auto", choices=["auto", "torch.export", "torchscript"],
                   help="exporter (auto: torch.export, falling back to TorchScript)")
    p.add_argument("--overwrite", action="store_true", help="replace FILE if it exists")


def run(args: argparse.Namespace) -> int:
    from gi_bench.baselines.export import export_model

    report = export_model(args.checkpoint, args.out, method=args.method, overwrite=args.overwrite)
    print(report.summary_line())
    return 0
