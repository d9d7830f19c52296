"""Write `test_inputs.json`: the identity of the v1 test split, from a generated copy of it.

Usage: python benchmarks/v1/record_inputs.py DATASET_DIR [--out benchmarks/v1/test_inputs.json]

DATASET_DIR holds `gi-bench generate --preset v1 --split test --out DATASET_DIR` (seed 0). The file
records, per scene, the sha256 of the inputs a model sees (scene.usdc, scene_points.parquet,
queries.parquet) and the dataset's inputs_sha256 (docs/data-format.md), which a submission names.
These are the same on every machine; the references are not (docs/benchmark.md). A test regenerates
the first scene and compares (tests/pipeline/test_v1_benchmark.py), so a machine of another kind
that drifts is caught.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

from gi_bench.dataset.manifest import INPUT_FILE_NAMES, Manifest
from gi_bench.files import atomic_write_text

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--out", type=Path, default=HERE / "test_inputs.json")
    args = ap.parse_args()
    manifest = Manifest.load(args.data / "manifest.json")
    if manifest.preset != "v1" or manifest.seed != 0 or set(manifest.splits) - {"test"}:
        raise SystemExit(f"{args.data}: expected the v1 test split of seed 0 alone")
    scenes = {}
    for sid in manifest.splits["test"]:
        scenes[sid] = {name: manifest.files[f"scenes/{sid}/{name}"] for name in INPUT_FILE_NAMES}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=HERE).stdout.strip()
    doc = {
        "benchmark": "gi-bench v1",
        "preset": manifest.preset,
        "seed": manifest.seed,
        "split": "test",
        "format_version": manifest.format_version,
        "gi_bench_version": manifest.gi_bench_version,
        "inputs_sha256": manifest.inputs_sha256,
        "recorded_at_commit": commit,
        "scenes": scenes,
    }
    atomic_write_text(args.out, json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {args.out} ({len(scenes)} scenes, inputs_sha256 {doc['inputs_sha256'][:12]}...)")


if __name__ == "__main__":
    main()
