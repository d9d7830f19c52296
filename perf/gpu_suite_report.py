"""summary.md of a `perf/gpu_suite.sh` run: read its folder, print Markdown.

    python perf/gpu_suite_report.py [--mode gpu|cpu-test] [--cpu-paths-per-s P] OUT

What it reads (each part says "not run" when its files are missing):
- ``stages.tsv``: each stage's status and seconds;
- ``env/log.txt``: the GPU, torch and Mitsuba lines;
- ``tiers/junit.xml``: tests passed / failed / skipped of the analytic tiers;
- ``render/data/run.json``: the reference paths, seconds and paths/s of the rendered scene, beside the CPU
  figure `--cpu-paths-per-s` (default: the `paper` reference estimator on this project's 2-core CPU,
  0.96 M paths/s, perf/RESULTS.md, "Budgets per split", 2026-12-19);
- ``scaling/*/scaling_summary.csv``: peak memory and seconds per model, kernel and size, ok or oom;
- ``train/run/log.csv`` and the checkpoint's training record (``train/log.txt``'s summary line): steps, steps/s and
  peak memory.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

CPU_PATHS_PER_S = 0.96e6  # perf/RESULTS.md, "Budgets per split": `paper` train 0, 2-core AMD EPYC, 2026-12-19


def _stages(root: Path) -> list[str]:
    path = root / "stages.tsv"
    if not path.is_file():
        return ["(no stages.tsv)"]
    rows = list(csv.DictReader(path.open(), delimiter="\t"))
    out = ["| stage | status | seconds |", "|---|---|---|"]
    out += [f"| {r['stage']} | {r['status']} | {r['seconds']} |" for r in rows]
    return out


def _env(root: Path) -> list[str]:
    path = root / "env" / "log.txt"
    if not path.is_file():
        return ["not run"]
    return ["```", *path.read_text(errors="replace").strip().splitlines()[:20], "```"]


def _tiers(root: Path) -> list[str]:
    path = root / "tiers" / "junit.xml"
    if not path.is_file():
        return ["not run (or it did not get as far as a report)"]
    suite = ET.parse(path).getroot()
    suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
    n, fail, err, skip = (int(suite.get(k, 0)) for k in ("tests", "failures", "errors", "skipped"))
    lines = [f"{n - fail - err - skip} passed, {fail} failed, {err} errors, {skip} skipped of {n} "
             f"(in {float(suite.get('time', 0)):.1f} s)"]
    for case in suite.iter("testcase"):
        for bad in list(case.findall("failure")) + list(case.findall("error")):
            lines.append(f"- {case.get('name')}: {(bad.get('message') or '').splitlines()[0][:200]}")
    return lines


def _render(root: Path, cpu_paths_per_s: float) -> list[str]:
    path = root / "render" / "data" / "run.json"
    if not path.is_file():
        return ["not run"]
    runs = json.loads(path.read_text()).get("runs", [])
    scenes = runs[-1].get("scenes", {}) if runs else {}
    lines = []
    for sid, rec in scenes.items():
        ref = rec.get("references") or {}
        renderer = rec.get("renderer") or {}
        if not ref:
            continue
        pps = float(ref.get("paths_per_s") or 0.0)
        lines.append(f"- {sid}: {ref.get('paths', 0):,} paths in {ref.get('seconds', 0):.1f} s = "
                     f"**{pps / 1e6:.2f} M paths/s** on {renderer.get('variant')} ({renderer.get('device')}); "
                     f"{pps / cpu_paths_per_s:.1f}x the CPU figure ({cpu_paths_per_s / 1e6:.2f} M paths/s); scene "
                     f"wall time {rec.get('wall_s', 0):.1f} s")
    return lines or ["no scene with references in run.json"]


def _gib(value: str) -> str:
    try:
        return f"{float(value) / 2**30:.3f}"
    except ValueError:
        return "–"


def _scaling(root: Path) -> list[str]:
    files = sorted((root / "scaling").glob("*/scaling_summary.csv"))
    if not files:
        return ["not run"]
    lines = ["| model | kernel | scene points | status | peak GiB | seconds |", "|---|---|---|---|---|---|"]
    for path in files:
        for r in csv.DictReader(path.open()):
            seconds = f"{float(r['seconds_median']):.3f}" if r.get("seconds_median") else "–"
            lines.append(f"| {r['model']} | {r['kernel'] or '–'} | {int(float(r['primitives'])):,} | {r['status']} | "
                         f"{_gib(r['peak_bytes_median'])} | {seconds} |")
    return lines


def _train(root: Path) -> list[str]:
    log = root / "train" / "run" / "log.csv"
    if not log.is_file():
        return ["not run"]
    rows = list(csv.DictReader(log.open()))
    if len(rows) < 2:
        return [f"{len(rows)} log row(s): too few for a rate"]
    first, last = rows[0], rows[-1]
    steps = int(last["step"]) - int(first["step"])
    seconds = float(last["wall_s"]) - float(first["wall_s"])
    lines = [f"{last['step']} steps in {float(last['wall_s']):.1f} s; **{steps / seconds:.3f} steps/s** from step "
             f"{first['step']} to {last['step']} (first steps' start-up left out); train loss "
             f"{float(first['train_loss']):.4f} -> {float(last['train_loss']):.4f}"]
    text = (root / "train" / "log.txt").read_text(errors="replace") if (root / "train" / "log.txt").is_file() else ""
    m = re.search(r"peak memory (\d+) MiB", text)
    if m:
        lines.append(f"peak memory {int(m.group(1)):,} MiB (CUDA: the tensors' high-water mark; CPU: peak RSS)")
    return lines


def report(root: Path, mode: str, cpu_paths_per_s: float) -> str:
    parts = [f"# gpu_suite ({mode})", "", *_stages(root), "", "## Machine", *_env(root), "",
             "## Analytic tiers of the reference estimator", *_tiers(root), "",
             "## References on the device", *_render(root, cpu_paths_per_s), "",
             "## Memory scaling (gi-bench scaling)", *_scaling(root), "",
             "## Training lte", *_train(root), ""]
    if mode != "gpu":
        parts.insert(1, "\nCPU test mode: tiny sizes, nothing here is a GPU figure.\n")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", help="the folder perf/gpu_suite.sh wrote")
    p.add_argument("--mode", default="gpu")
    p.add_argument("--cpu-paths-per-s", type=float, default=CPU_PATHS_PER_S)
    args = p.parse_args(argv)
    print(report(Path(args.out), args.mode, args.cpu_paths_per_s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
