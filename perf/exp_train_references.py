"""Do cheap train references cost a model anything? The same model, trained the same steps on the same `small`
scenes with precise (2 %) and with cheap (the preset's train setting) references, scored on the same val scenes.

Usage: python perf/exp_train_references.py --precise DIR --cheap DIR --out RUNS [--steps 200] [--seeds 0,1]
                                           [--model lte] [--model-preset tiny] [--queries-per-scene 2048]
                                           [--scenes-per-step 1] [--lr 1e-3] [--arms precise,cheap] [--train-only]

The two datasets (made by the commands in perf/RESULTS.md) hold the same scenes and query points: only the train
split's references differ (their val/test point sets and references are byte-identical, checked here by sha256).
For each arm and seed, `gi-bench train` runs in its own process into RUNS/<arm>-<seed>/model.pt (a finished run is
kept: rerun the command to resume after an interruption); every checkpoint is then scored on the val (and test)
split of the precise dataset the way `gi-bench train` scores val (`baselines.train.evaluate`: the training loss,
relative L2 of log1p values, and PSNR of log1p values, all val queries). The noise of the comparison is the seed-
to-seed spread: the difference of the arm means with its standard error sqrt(s²_cheap/n + s²_precise/n), and,
paired by seed (same initialization and batches), the mean per-seed difference with its standard error and t.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402


def _digest(root: Path, split: str) -> str:
    manifest = json.loads((root / "manifest.json").read_text())
    ids = manifest["splits"][split]
    h = hashlib.sha256()
    for rel, digest in sorted(manifest["files"].items()):
        # the point sets and references (meta.json and the USD carry the dataset's provenance, which names the
        # train override, so they differ)
        if any(rel.startswith(f"scenes/{sid}/") for sid in ids) and rel.endswith(".parquet"):
            h.update(f"{rel} {digest}\n".encode())
    return h.hexdigest()


def _finished(ckpt: Path, steps: int) -> bool:
    log = ckpt.with_name("log.csv")
    if not ckpt.exists() or not log.exists():
        return False
    rows = log.read_text().strip().splitlines()
    return len(rows) > 1 and rows[-1].split(",")[0] == str(steps)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--precise", required=True, type=Path)
    ap.add_argument("--cheap", required=True, type=Path)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--model", default="lte")
    ap.add_argument("--model-preset", default="tiny")
    ap.add_argument("--queries-per-scene", type=int, default=2048)
    ap.add_argument("--scenes-per-step", type=int, default=1)
    ap.add_argument("--lr", default="1e-3")
    ap.add_argument("--arms", default="precise,cheap", help="which arms to train (all are scored)")
    ap.add_argument("--train-only", action="store_true", help="train the --arms runs, do not score")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    exe = Path(sys.executable).with_name("gi-bench")
    arms = {"precise": args.precise, "cheap": args.cheap}
    for seed in seeds:
        for arm in args.arms.split(","):
            data = arms[arm]
            ckpt = args.out / f"{arm}-{seed}" / "model.pt"
            if _finished(ckpt, args.steps):
                continue
            cmd = [str(exe), "train", "--data", str(data), "--model", args.model, "--preset", args.model_preset,
                   "--steps", str(args.steps), "--seed", str(seed), "--out", str(ckpt), "--device", "cpu",
                   "--val-every", "0", "--queries-per-scene", str(args.queries_per_scene),
                   "--scenes-per-step", str(args.scenes_per_step), "--lr", args.lr,
                   "--checkpoint-every", "50"]
            cmd.append("--resume" if ckpt.exists() else "--overwrite")
            print(" ".join(cmd), flush=True)
            subprocess.run(cmd, check=True)
    if args.train_only:
        return
    for split in ("val", "test"):
        if _digest(args.precise, split) != _digest(args.cheap, split):
            sys.exit(f"the {split} splits of the two datasets differ: make both with the commands in perf/RESULTS.md")

    import torch

    from gi_bench.baselines.checkpoint import load_checkpoint
    from gi_bench.baselines.train import constant_baseline, evaluate
    from gi_bench.dataset.torch_data import open_split

    torch.set_num_threads(2)
    scores: dict = {}
    for split in ("val", "test"):
        info = open_split(args.precise, split)
        scores[split] = {"constant (fitted to precise train)": constant_baseline(open_split(args.precise, "train"),
                                                                                 info, 1 << 30, "cpu")}
        for arm in arms:
            scores[split][arm] = {seed: evaluate(load_checkpoint(args.out / f"{arm}-{seed}" / "model.pt")[0].eval(),
                                                 info, 1 << 30, "cpu") for seed in seeds}
    summary = {}
    for split in ("val", "test"):
        summary[split] = {}
        for metric in ("loss", "psnr_log1p"):
            per = {arm: [scores[split][arm][s][metric] for s in seeds] for arm in arms}
            mean = {arm: statistics.mean(v) for arm, v in per.items()}
            sd = {arm: statistics.stdev(v) if len(v) > 1 else float("nan") for arm, v in per.items()}
            se = math.sqrt(sum(sd[a] ** 2 / len(seeds) for a in arms))
            diff = mean["cheap"] - mean["precise"]
            # paired by seed (same initialization and batches, only the targets differ): a sharper test
            paired = [c - q for c, q in zip(per["cheap"], per["precise"], strict=True)]
            paired_se = statistics.stdev(paired) / math.sqrt(len(paired)) if len(paired) > 1 else float("nan")
            summary[split][metric] = {"per_seed": per, "mean": mean, "sd": sd, "cheap_minus_precise": diff,
                                      "se_of_difference": se, "within_2se": abs(diff) <= 2 * se,
                                      "paired_differences": paired, "paired_se": paired_se,
                                      "paired_t": diff / paired_se if paired_se > 0 else float("nan")}
        print(split, json.dumps(summary[split], indent=1), flush=True)
    emit({"bench": "train_references", "steps": args.steps, "seeds": seeds, "model": args.model,
          "model_preset": args.model_preset, "queries_per_scene": args.queries_per_scene,
          "scenes_per_step": args.scenes_per_step, "lr": args.lr, "scores": scores, "summary": summary})


if __name__ == "__main__":
    main()
