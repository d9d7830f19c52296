"""Run every issue-2 benchmark in fresh processes and rewrite perf/RESULTS.md's generated part.

Usage: python perf/run_all.py [--quick]
Each benchmark is its own process so peak-memory figures are per benchmark.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import machine  # noqa: E402

BLOCKS = {"issue2": ("<!-- generated:issue2:begin -->", "<!-- generated:issue2:end -->"),
          "issue3": ("<!-- generated:issue3:begin -->", "<!-- generated:issue3:end -->"),
          "issue5": ("<!-- generated:issue5:begin -->", "<!-- generated:issue5:end -->")}


def bench(script: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, str(HERE / script), *args], capture_output=True, text=True)
    sys.stdout.write(proc.stdout)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"{script} failed")
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    return json.loads(lines[-1][len("RESULT "):])


def write_block(name: str, rows: list, note: str) -> None:
    begin, end = BLOCKS[name]
    stamp = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    table = [f"Measured {stamp} on {machine()} ({note}).", "",
             "| benchmark | target | measured | met |", "|---|---|---|---|"]
    table += [f"| {a} | {b} | {c} | {('yes' if ok else '**no**') if b not in ('none', 'measure') else '–'} |"
              for a, b, c, ok in rows]
    block = "\n".join([begin, *table, end])
    path = HERE / "RESULTS.md"
    text = path.read_text() if path.exists() else "# Performance results\n"
    if begin in text:
        text = text[: text.index(begin)] + block + text[text.index(end) + len(end):]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    path.write_text(text)
    print(block)


def issue3(quick: bool) -> None:
    est = bench("bench_estimator.py", "--repeat", "3")
    adaptive = bench("bench_adaptive.py")
    cost = bench("bench_reference_cost.py", "--subset", "16384" if quick else "32768")
    dask = bench("bench_dask.py", "--preset", "tiny", "--scenes", "16", "--repeat", "1" if quick else "2",
                 "--no-local")
    # the target (>= 1.7x on `small`) is a steady-state figure from task intervals (18-39 min here);
    # --quick keeps only the whole-run `tiny` ratio, which start-up and compilation bound
    steady = None if quick else bench("bench_dask.py", "--preset", "small", "--steady")
    sc = cost["scenes"][0]
    rows = [
        ("query-point estimator paths/s vs `mi.render` paths/s (same scene, equal spp)", "≥ 0.9×",
         f"{est['ratio']:.2f}× ({est['estimator_paths_per_s'] / 1e6:.2f} vs {est['render_paths_per_s'] / 1e6:.2f} "
         f"M paths/s, {est['res']}² × {est['spp']} spp, median of {est['repeat']})", est["ratio"] >= 0.9),
        ("adaptive vs fixed spp: samples for the same 95th-percentile relative error", "≥ 2× fewer",
         f"{adaptive['ratio']:.2f}× ({adaptive['samples_adaptive']:,} vs {adaptive['samples_fixed']:,} samples; "
         f"e95 {adaptive['e95_adaptive']:.3f} adaptive vs {adaptive['e95_fixed']:.3f} at {adaptive['fixed_spp']} "
         f"fixed spp; `{adaptive['preset']}` scene {adaptive['index']}, {adaptive['points']} points, "
         f"target {adaptive['target']})", adaptive["ratio"] >= 2.0),
        ("`paper` scene references (2,097,152 queries + 4 views at 512², 2 % target, 32–4096 spp)", "measure",
         f"{sc['seconds']:.0f} s for a random {cost['subset']:,}-query subset ({sc['samples']:,} samples, "
         f"{sc['paths_per_s'] / 1e6:.2f} M paths/s, median spp {sc['spp_median']:.0f}, p95 rel. error "
         f"{100 * sc['rel_error_p95']:.1f} %; views {sc.get('views_projected_s', 0) / 3600:.1f} h of it) "
         f"→ projected {cost['projected_s_per_scene'] / 3600:.1f} h per scene, "
         f"{cost['projected_machine_hours_14k']:,.0f} machine-hours = {cost['projected_core_hours_14k']:,.0f} "
         f"core-hours for 14,000 scenes", True),
        ("(for comparison) `--executor dask` whole-run wall ratio, 2 single-threaded workers vs 1 (`tiny`, "
         "references on: worker start-up and kernel compilation weigh)", "none",
         f"{dask['speedup']:.2f}× ({dask['median_dask_1_worker_s']:.1f} s vs {dask['median_dask_2_workers_s']:.1f} s, "
         f"{dask['scenes']} scenes, median of {dask['repeat']})", True),
    ]
    if steady is not None:
        alone, beside = steady["alone_s"], steady["beside_busy_s"]
        per_scene = "; ".join(f"`{k}` {alone[k]:.1f} s alone, {beside[k]:.1f} s beside a busy worker"
                              for k in steady["scenes"])
        rows.append(("`--executor dask` on `small`, references on: 2 single-threaded workers vs 1, steady state "
                     "(`bench_dask.py --steady`)", "≥ 1.7×",
                     f"{steady['speedup']:.2f}× = 2·Σalone / Σbeside over {len(steady['scenes'])} scenes "
                     f"({per_scene})", steady["speedup"] >= 1.7))
    write_block("issue3", rows, f"`python perf/run_all.py{' --quick' if quick else ''}`")


def issue5(quick: bool) -> None:
    ev = bench("bench_evaluate.py", "--repeat", "3" if quick else "7")
    val = bench("bench_validate.py")
    rows = [
        ("`gi-bench evaluate` overhead over the model's own inference (shipped lte-tiny, `tiny` test split)", "≤ 10 %",
         f"{100 * ev['overhead']:.1f} % ({ev['evaluate_s']:.3f} s vs {ev['inference_s']:.3f} s load + inference, "
         f"{ev['queries']:,} queries, median of {ev['repeat']})", ev["overhead"] <= 0.10),
        ("`gi-bench validate` on a 10-million-row submission", "≤ 30 s",
         f"{val['validate_s']:.1f} s with `--data` ({val['validate_no_data_s']:.1f} s without)",
         val["validate_s"] <= 30.0),
    ]
    write_block("issue5", rows, f"`python perf/run_all.py --only issue5{' --quick' if quick else ''}`")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--only", choices=list(BLOCKS), help="run one issue's benchmarks")
    args = ap.parse_args()
    if args.only in (None, "issue5"):
        issue5(args.quick)
    if args.only == "issue5":
        return
    if args.only != "issue2":
        issue3(args.quick)
    if args.only == "issue3":
        return
    n = "2" if args.quick else "5"
    tiny = bench("bench_scene.py", "--preset", "tiny", "--scenes", n)
    mega = bench("bench_scene.py", "--preset", "mega", "--scenes", "1" if args.quick else "3")
    points = bench("bench_points.py", "--scenes", "1" if args.quick else "3")
    # throughput is a steady-state figure: `paper` scenes (~3 s each) dwarf the ~1 s start-up of
    # a worker process; the `small` row shows the start-up-bound case for comparison
    workers = bench("bench_workers.py", "--preset", "paper", "--scenes", "16", "--repeat", "1" if args.quick else "2")
    workers_small = bench("bench_workers.py", "--preset", "small", "--scenes", "8", "--repeat", "1")
    rows = [
        ("`tiny` scene: generate + write + sample", "≤ 2 s",
         f"{tiny['median']['total']:.2f} s median of {tiny['scenes']} (max {tiny['max_total_s']:.2f} s; "
         f"generate {tiny['median']['generate']:.2f}, write {tiny['median']['write']:.2f}, "
         f"sample {tiny['median']['sample']:.2f})", tiny["median"]["total"] <= 2.0),
        ("`mega` scene (≥ 1M triangles): generate + write + sample", "≤ 60 s",
         f"{mega['median']['total']:.1f} s median of {mega['scenes']} (≥ {mega['min_triangles']:,} triangles; "
         f"generate {mega['median']['generate']:.1f}, write {mega['median']['write']:.1f}, "
         f"sample {mega['median']['sample']:.1f})",
         mega["median"]["total"] <= 60.0 and mega["min_triangles"] >= 1_000_000),
        ("`mega` scene peak memory", "≤ 4 GB", f"{mega['peak_rss_mib'] / 1024:.2f} GiB peak RSS",
         mega["peak_rss_mib"] <= 4 * 1024),
        ("`paper` point sets: 20k scene points + 2,097,152 queries", "≤ 10 s",
         f"{points['median_s']:.2f} s median of {points['scenes']} (max {points['max_s']:.2f} s)",
         points["median_s"] <= 10.0),
        ("`--workers 2` throughput vs 1 worker (generation without references)", "≥ 1.7×",
         f"{workers['speedup']:.2f}× ({workers['median_1_worker_s']:.1f} s vs {workers['median_2_workers_s']:.1f} s, "
         f"{workers['scenes']} `{workers['preset']}` scenes, median of {workers['repeat']})",
         workers["speedup"] >= 1.7),
        ("(for comparison) `--workers 2` on tiny workloads", "none",
         f"{workers_small['speedup']:.2f}× ({workers_small['median_1_worker_s']:.1f} s vs "
         f"{workers_small['median_2_workers_s']:.1f} s, {workers_small['scenes']} `small` scenes: worker start-up "
         "dominates)", True),
    ]
    write_block("issue2", rows, f"`python perf/run_all.py{' --quick' if args.quick else ''}`")


if __name__ == "__main__":
    main()
