"""`gi-bench demo`: the whole journey of a user on the embedded `tiny` preset, resumable step by step.

    DIR/dataset/                 gi-bench generate --preset tiny (with references)
    DIR/submissions/<method>/    gi-bench evaluate on the test split: the two shipped checkpoints
                                 (checkpoints/lte-tiny, checkpoints/renderformer-tiny) and the constant anchor,
                                 each scored (results.json + per-view PNGs)
    DIR/tradeoff/                gi-bench tradeoff: path tracing at 1, 2, 4, ... spp against the models
    DIR/scaling/                 gi-bench scaling: peak memory and time against scene size (LTE against the
                                 RenderFormer baseline's two attention kernels), a small CPU sweep
    DIR/stress/                  gi-bench stress --profile quick: references, the shipped models and the metrics at
                                 the edges (light over 10 decades, far-away scenes, degenerate geometry, ...)
    DIR/site/index.html          gi-bench leaderboard over all of the above

Each step is skipped when its output is complete (a rerun after an interruption goes on from there);
the leaderboard is rebuilt every time. A checkout of gi-bench ships the checkpoints; an installed copy
without them evaluates the constant anchor only and says so.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from gi_bench.benchmark.leaderboard import build_leaderboard
from gi_bench.benchmark.scaling import ScalingConfig, run_scaling
from gi_bench.benchmark.tradeoff import TradeoffConfig, format_table, run_tradeoff
from gi_bench.errors import UsageError

DEMO_SPLIT = "test"
SHIPPED = ("lte-tiny", "renderformer-tiny")
# small enough for a 2-core laptop in about a minute, large enough to show the slopes apart
DEMO_SCALING_PRIMITIVES = (1024, 4096, 8192)
DEMO_SCALING_QUERIES = 4096


@dataclass
class DemoReport:
    out: Path
    dataset_table: str
    results_table: str
    tradeoff_table: str
    scaling_table: str
    stress_line: str
    site: Path
    notes: list[str] = field(default_factory=list)

    def text(self) -> str:
        parts = ["== dataset (gi-bench generate --preset tiny) ==", self.dataset_table, "",
                 f"== scores on the {DEMO_SPLIT} split (gi-bench evaluate + score) ==", self.results_table, "",
                 "== run time against error (gi-bench tradeoff) ==", self.tradeoff_table, "",
                 "== memory scaling (gi-bench scaling) ==", self.scaling_table, "",
                 "== numerical stability (gi-bench stress --profile quick) ==", self.stress_line, ""]
        parts += [f"note: {n}" for n in self.notes]
        parts.append(f"leaderboard page: {self.site / 'index.html'} (open it in a browser; no server needed)")
        return "\n".join(parts)


def _evaluate_in_subprocess(model: str, data: Path, sub: Path, name: str, overwrite: bool) -> None:
    cmd = [sys.executable, "-m", "gi_bench.cli", "evaluate", model, "--data", str(data), "--split", DEMO_SPLIT,
           "--out", str(sub), "--name", name, *(["--overwrite"] if overwrite else [])]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise UsageError(f"evaluating {name} failed: {last.removeprefix('gi-bench: error: ')}")


def checkpoints_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "checkpoints"


def _say(text: str) -> None:
    print(f"gi-bench demo: {text}", file=sys.stderr, flush=True)


def run_demo(out: str | Path, workers: int = 1, overwrite: bool = False, executor: str = "local",
             dask_address: str | None = None) -> DemoReport:
    from gi_bench.benchmark.score import results_table
    from gi_bench.pipeline.generate import GenerateConfig, generate_dataset

    out = Path(out).expanduser().absolute()
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is an existing file; choose a folder for the demo")
    data = out / "dataset"
    gen_config = GenerateConfig(out=data, preset="tiny", seed=0, workers=workers, overwrite=overwrite,
                                executor=executor, dask_address=dask_address)
    problems = gen_config.validate()
    if problems:  # before any progress line: bad arguments are one line and nothing else
        raise UsageError(" / ".join(problems))
    _say(f"1/6 dataset: generating the tiny preset into {str(data)!r} (resumes)")
    gen = generate_dataset(gen_config)

    notes = []
    models = []
    for name in SHIPPED:
        path = checkpoints_dir() / name / "model.pt"
        if path.is_file():
            models.append((name, str(path)))
        else:
            notes.append(f"shipped checkpoint {name} not found at {str(path)!r} (an installed copy without the "
                         "repository's checkpoints/); evaluated the constant anchor only")
    models.append(("constant", "constant"))
    results = []
    for k, (name, model) in enumerate(models, 1):
        sub = out / "submissions" / name
        done = (sub / "submission.json").is_file() and (sub / "results.json").is_file()
        if done and not overwrite:
            _say(f"2/6 evaluate [{k}/{len(models)}] {name}: already scored in {str(sub)!r}")
        else:
            _say(f"2/6 evaluate [{k}/{len(models)}] {name} on the {DEMO_SPLIT} split (a fresh process, so that its "
                 "peak memory is its own)")
            _evaluate_in_subprocess(model, data, sub, name, overwrite=overwrite or (sub / "submission.json").exists())
        results.append(sub / "results.json")
    docs = [json.loads(p.read_text()) for p in results]

    trade_dir = out / "tradeoff"
    if (trade_dir / "tradeoff.json").is_file() and not overwrite:
        _say("3/6 tradeoff: already done")
        summary = json.loads((trade_dir / "tradeoff.json").read_text())
        tradeoff_table = format_table(summary)
    else:
        _say("3/6 tradeoff: path tracing at 1, 2, 4, ... spp against each model's inference")
        report = run_tradeoff(TradeoffConfig(data=data, out=trade_dir, split=DEMO_SPLIT,
                                             submissions=tuple(r.parent for r in results), overwrite=True))
        tradeoff_table = report.table

    scale_dir = out / "scaling"
    _say("4/6 scaling: peak memory and time against scene size (each point a fresh process; resumes)")
    scaling = run_scaling(ScalingConfig(out=str(scale_dir), models=("lte", "renderformer"),
                                        primitives=DEMO_SCALING_PRIMITIVES, queries=DEMO_SCALING_QUERIES, repeats=1,
                                        overwrite=overwrite))
    stress_dir = out / "stress"
    if (stress_dir / "stress.json").is_file() and not overwrite:
        _say("5/6 stress: already done")
        stress_doc = json.loads((stress_dir / "stress.json").read_text())
        passed, total = stress_doc["passed"], stress_doc["total"]
    else:
        from gi_bench.benchmark.stress.suite import StressConfig, default_models, run_stress

        _say("5/6 stress: the quick profile of the numerical-stability suite")
        stressed = run_stress(StressConfig(out=stress_dir, models=tuple(default_models()), profile="quick",
                                           overwrite=True))
        passed, total = sum(c.passed for c in stressed.checks), len(stressed.checks)
    stress_line = f"{passed} of {total} checks passed (report {stress_dir / 'stress.md'})"
    _say("6/6 leaderboard")
    site = build_leaderboard(results, out / "site", tradeoff=trade_dir, scaling=scale_dir, overwrite=True,
                             stress=stress_dir)
    return DemoReport(out=out, dataset_table=gen.table(), results_table=results_table(docs),
                      tradeoff_table=tradeoff_table, scaling_table=scaling.table(), stress_line=stress_line,
                      site=site.out, notes=notes)


