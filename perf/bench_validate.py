"""Timing of `validate_submission` on a large synthetic submission (issue 5 target: 10M rows in <= 30 s).

Writes a minimal dataset folder (manifest.json + one queries.parquet per scene, written with
gi-bench's own writers; no scene files, which validation does not read) and a matching valid
submission with the rows in random order, then times validation with and without the dataset.

    .venv/bin/python perf/bench_validate.py [--scenes 100] [--queries 100000] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, peak_rss_mib, single_thread  # noqa: E402


def build(root: Path, scenes: int, queries: int, seed: int = 0) -> tuple[Path, Path]:
    import pyarrow as pa

    from gi_bench.benchmark.submission import write_predictions
    from gi_bench.dataset.io import write_queries
    from gi_bench.dataset.layout import QUERIES_NAME, DatasetLayout, scene_id
    from gi_bench.dataset.manifest import Manifest
    from gi_bench.dataset.schema import FORMAT_VERSION
    from gi_bench.files import sha256_file

    rng = np.random.default_rng(seed)
    data, sub = root / "data", root / "sub"
    layout = DatasetLayout(data)
    ids = [scene_id("val", 1_000_000 + k) for k in range(scenes)]
    values = np.zeros((queries, 9), np.float32)
    for sid in ids:
        layout.scene_dir(sid).mkdir(parents=True)
        write_queries(layout.scene_file(sid, QUERIES_NAME), values)
    manifest = Manifest(format_version=FORMAT_VERSION, gi_bench_version="perf", preset="synthetic",
                        preset_config={"name": "synthetic"}, seed=seed, num_scenes=scenes, splits={"val": ids},
                        files={})
    layout.manifest_path.write_text(manifest.to_json())

    n = scenes * queries
    order = rng.permutation(n)
    scene_codes = (order // queries).astype(np.int32)
    qid = (order % queries).astype(np.uint32)
    scene_col = pa.DictionaryArray.from_arrays(pa.array(scene_codes), pa.array(ids))
    irr = rng.uniform(0.0, 10.0, size=(n, 3)).astype(np.float32)
    sub.mkdir()
    block = write_predictions(sub / "predictions.parquet", scene_col, qid, irr)
    timing = {"encoder_s": 0.2, "decoder_s": 0.4, "peak_memory_bytes": 1 << 30, "device": "cuda"}
    doc = {"schema_version": "1.0", "kind": "gi-bench-submission",
           "model": {"name": "synthetic", "version": "0", "parameters": 0},
           "training_data": {"description": "none"},
           "hardware": {"device": "cuda", "name": "synthetic", "memory_bytes": 1 << 36},
           "timings": {"scenes": {sid: timing for sid in ids},
                       "total": {"encoder_s": 0.2 * scenes, "decoder_s": 0.4 * scenes, "peak_memory_bytes": 1 << 30}},
           "dataset": {"format_version": FORMAT_VERSION, "split": "val",
                       "manifest_sha256": sha256_file(layout.manifest_path)},
           "predictions": block}
    (sub / "submission.json").write_text(json.dumps(doc, indent=2))
    return data, sub


def main() -> None:
    single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100)
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--keep", type=Path, default=None, help="build into this folder and keep it")
    args = ap.parse_args()

    from gi_bench.benchmark.submission import validate_submission

    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        data, sub = build(root, args.scenes, args.queries)
        build_s = time.perf_counter() - t0
        size = (sub / "predictions.parquet").stat().st_size

        t0 = time.perf_counter()
        problems = validate_submission(sub, data)
        with_data_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        problems_no_data = validate_submission(sub)
        no_data_s = time.perf_counter() - t0
    if problems or problems_no_data:
        raise SystemExit(f"the synthetic submission should be valid, got: {problems + problems_no_data}")
    rows = args.scenes * args.queries
    emit({"name": "validate_submission", "rows": rows, "scenes": args.scenes, "file_mib": round(size / 2**20, 1),
          "validate_s": round(with_data_s, 2), "validate_no_data_s": round(no_data_s, 2),
          "build_s": round(build_s, 1), "target_s": 30.0, "meets_target": with_data_s <= 30.0,
          "peak_rss_mib": round(peak_rss_mib(), 0), "machine": machine()})


if __name__ == "__main__":
    main()
