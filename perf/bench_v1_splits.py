"""What each split of the v1 benchmark costs to regenerate (issue 14).

Usage: python perf/bench_v1_splits.py --split test --out DIR [--num-scenes K] [--workers W]
       python perf/bench_v1_splits.py --summarize DIR [DIR ...]

Runs `gi-bench generate --preset v1 --split SPLIT --out DIR` (all of the split, or its first K scenes,
resuming when DIR holds some already), then reads what the run log (`run.json`) recorded of every
scene that was generated: wall seconds, the Mitsuba samples of the surface references and of each
view's raster references. The figures:

- the split's wall time on this machine, measured when the whole split was generated here, or
  projected from the first K scenes (the run's wall seconds per scene, start-up included, × the
  split's size);
- samples per scene (machine-independent; the same on any machine up to the adaptive stopping);
- core-hours: each scene's wall seconds × the cores it used (with ``--workers 1`` one process uses
  every core of the machine, an upper bound since part of a scene is single-threaded; with
  ``--workers W`` > 1 each process is single-threaded, one core), summed and projected to the
  split: what ``--executor dask`` on a cluster of single-threaded workers needs.

One `RESULT` line per dataset folder. Timings depend on the load of the machine: run it alone.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine  # noqa: E402


def summarize(folder: Path) -> dict:
    from gi_bench.generators.presets import get_preset

    log = json.loads((folder / "run.json").read_text())
    scenes: dict[str, dict] = {}
    for record in log["runs"]:  # the latest run that generated a scene holds its figures
        for sid, run in record["scenes"].items():
            if run.get("status") == "generated":
                scenes[sid] = run
    splits = {sid.split("_")[0] for sid in scenes}
    if len(splits) != 1:
        raise SystemExit(f"{folder}: expected the scenes of one split, got {sorted(splits)}")
    split = splits.pop()
    metas = [json.loads((folder / "scenes" / sid / "meta.json").read_text()) for sid in sorted(scenes)]
    preset = get_preset(metas[0]["preset"])
    wall = [float(r["wall_s"]) for r in scenes.values()]
    ref_samples = [int((r.get("references") or {}).get("paths", 0)) for r in scenes.values()]
    view_samples = [sum(int(v.get("ground_truth_paths", 0)) for v in (r.get("views") or [])) for r in scenes.values()]
    ref_s = [float((r.get("references") or {}).get("seconds", 0.0)) for r in scenes.values()]
    view_s = [sum(float(v.get("ground_truth_s", 0.0)) + float(v.get("path_traced_s", 0.0))
                  for v in (r.get("views") or [])) for r in scenes.values()]
    total = [r + v for r, v in zip(ref_samples, view_samples, strict=True)]
    size = preset.split_size(split)
    done = len(scenes)
    cores = os.cpu_count() or 1
    mean_s = statistics.fmean(wall)
    last = log["runs"][-1]
    workers = int(last.get("workers") or 1)
    # one process uses every core (Mitsuba's threads); W worker processes are single-threaded each
    cores_per_scene = cores if workers == 1 else 1
    run_wall = last.get("wall_s")
    per_scene_s = run_wall / done if run_wall and len(log["runs"]) == 1 else mean_s / workers
    rel_med = [m["references"]["rel_error_median"] for m in metas]
    rel_p95 = [m["references"]["rel_error_p95"] for m in metas]
    return {
        "benchmark": "v1_split_cost",
        "machine": machine(),
        "folder": str(folder),
        "split": split,
        "scenes_generated": done,
        "split_size": size,
        "complete": done == size,
        "settings": metas[0]["references"]["split_settings"],
        "complete_manifest": (folder / "manifest.json").is_file(),
        "wall_s_total_of_generated": round(sum(wall), 1),
        "scene_wall_s_median": round(statistics.median(wall), 2),
        "scene_wall_s_mean": round(mean_s, 2),
        "scene_wall_s_max": round(max(wall), 2),
        "workers": workers,
        "run_seconds_per_scene": round(per_scene_s, 3),
        "split_hours": round(per_scene_s * size / 3600, 3),
        "split_hours_measured": done == size,
        "core_hours": round(mean_s * size * cores_per_scene / 3600, 3),
        "cores": cores,
        "samples_per_scene_median": int(statistics.median(total)),
        "surface_samples_median": int(statistics.median(ref_samples)),
        "view_samples_median": int(statistics.median(view_samples)),
        "surface_reference_s_median": round(statistics.median(ref_s), 2),
        "view_s_median": round(statistics.median(view_s), 2),
        "samples_total_projected": int(statistics.fmean(total) * size),
        "rel_error_median_median": round(statistics.median(rel_med), 4),
        "rel_error_p95_median": round(statistics.median(rel_p95), 4),
        "rel_error_p95_max": round(max(rel_p95), 4),
        "run_wall_s": [r.get("wall_s") for r in log["runs"]],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", choices=("train", "val", "test"))
    ap.add_argument("--out", type=Path)
    ap.add_argument("--num-scenes", type=int, default=None)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--summarize", type=Path, nargs="+", default=None, metavar="DIR")
    args = ap.parse_args()
    if args.summarize:
        for folder in args.summarize:
            emit(summarize(folder))
        return
    if args.split is None or args.out is None:
        ap.error("--split and --out are needed (or --summarize DIR)")
    cmd = [sys.executable, "-m", "gi_bench.cli", "generate", "--preset", "v1", "--split", args.split,
           "--out", str(args.out), "--workers", str(args.workers)]
    if args.num_scenes is not None:
        cmd += ["--num-scenes", str(args.num_scenes)]
    subprocess.run(cmd, check=True)
    emit(summarize(args.out))


if __name__ == "__main__":
    main()
