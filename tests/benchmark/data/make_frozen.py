"""Rebuild the frozen submission of tests/benchmark/test_score.py (run only when the scoring rules change on purpose).

    .venv/bin/python tests/benchmark/data/make_frozen.py /path/to/tiny-dataset

Copies the val scene of a tiny dataset (only the files scoring reads: queries, ground truth, the view's
EXR and JSON; plus the manifest), writes a submission whose predictions are the references perturbed
deterministically (E · (1 + 0.3 sin(query_id)), so every metric is finite and non-trivial), and scores it
into frozen/results.json. The test re-scores it and compares every number.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent / "frozen"
FILES = ("queries.parquet", "ground_truth.parquet", "views/view_00.exr", "views/view_00.json")


def main(source: Path) -> None:
    from gi_bench.benchmark.score import ScoreConfig, score_submission
    from gi_bench.benchmark.submission import write_predictions
    from gi_bench.dataset.io import read_ground_truth
    from gi_bench.dataset.manifest import Manifest
    from gi_bench.files import sha256_file

    shutil.rmtree(HERE, ignore_errors=True)
    data = HERE / "dataset"
    manifest = json.loads((source / "manifest.json").read_text())
    (data).mkdir(parents=True)
    shutil.copyfile(source / "manifest.json", data / "manifest.json")
    sid = manifest["splits"]["val"][0]
    for name in FILES:
        dst = data / "scenes" / sid / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source / "scenes" / sid / name, dst)
    gt = read_ground_truth(data / "scenes" / sid / "ground_truth.parquet")
    qid = gt["query_id"]
    pred = (gt["irradiance"] * (1.0 + 0.3 * np.sin(qid.astype(np.float64)))[:, None]).astype(np.float32)
    sub = HERE / "submission"
    block = write_predictions(sub / "predictions.parquet", sid, qid, pred)
    doc = {
        "schema_version": "1.0", "kind": "gi-bench-submission", "created_utc": "2026-12-16T00:00:00Z",
        "model": {"name": "frozen-perturbed-reference", "version": "1", "parameters": 0},
        "training_data": {"description": "none"},
        "hardware": {"device": "cpu", "name": "n/a", "memory_bytes": 0},
        "timings": {"scenes": {sid: {"encoder_s": 1.0, "decoder_s": 2.0, "peak_memory_bytes": 1048576, "device": "cpu",
                                     "queries": int(len(qid))}},
                    "total": {"encoder_s": 1.0, "decoder_s": 2.0, "peak_memory_bytes": 1048576}},
        "dataset": {"format_version": manifest["format_version"],
                    "inputs_sha256": Manifest.load(data / "manifest.json").split_inputs_sha256["val"],
                    "manifest_sha256": sha256_file(data / "manifest.json"),
                    "preset": manifest["preset"], "seed": manifest["seed"], "num_scenes": manifest["num_scenes"],
                    "split": "val"},
        "predictions": block,
    }
    (sub / "submission.json").write_text(json.dumps(doc, indent=1) + "\n")
    score_submission(ScoreConfig(submission=sub, data=data, out=HERE / "results.json", images=False))
    print(f"wrote {HERE}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
