"""Build perf/leaderboard-v1/: the shipped models and the constants scored on the v1 test split, their time against
error beside path tracing, and the leaderboard page built from them.

    python perf/leaderboard_v1.py --data V1_TEST --work DIR [--out perf/leaderboard-v1] [--max-spp N]
                                  [--any-split] NAME=MODEL [NAME=MODEL ...]

MODEL is what `gi-bench evaluate` takes: a checkpoint (e.g. checkpoints/lte-v1/model.pt) or the built-in anchor
``constant`` (1 W/m² everywhere). For each entry, in order:

1. ``gi-bench evaluate MODEL --data V1_TEST --split test --out DIR/subs/NAME --name NAME`` (resumable: a rerun
   scores only the scenes a folder lacks; the submissions, with their predictions, stay in DIR, they are large);
2. its results.json is copied to OUT/results/NAME.json;

then ``gi-bench tradeoff`` of every submission against Mitsuba path tracing on the same views (OUT/tradeoff; spp up
to `--max-spp`, one render per setting) and ``gi-bench leaderboard`` of the results with that trade-off
(OUT/site/index.html; from the copied results, so without the per-view images, which stay in the submissions:
`gi-bench leaderboard DIR/subs/*/results.json` makes the page with them). Refuses a dataset whose test inputs are
not the official v1 test split (benchmarks/v1/test_inputs.json) unless --any-split is given (the tests build the
page from a `tiny` dataset).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OFFICIAL = REPO / "benchmarks" / "v1" / "test_inputs.json"


def _gi(*args: str) -> None:
    cmd = [sys.executable, "-m", "gi_bench.cli", *args]
    print("$ gi-bench " + " ".join(args), flush=True)
    subprocess.run(cmd, check=True, env={**os.environ, "PYTHONPATH": str(REPO)})


def _entries(items: list[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        name, sep, model = item.partition("=")
        if not sep or not name or not model:
            raise SystemExit(f"leaderboard_v1: entry {item!r} is not NAME=MODEL; e.g. lte=checkpoints/lte-v1/model.pt")
        out.append((name, model))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise SystemExit("leaderboard_v1: two entries share a name; give each its own NAME")
    return out


def official_problem(data: Path) -> str | None:
    """Why `data` is not the official v1 test split (None when it is)."""
    manifest = json.loads((data / "manifest.json").read_text())
    want = json.loads(OFFICIAL.read_text())["inputs_sha256"]
    have = (manifest.get("split_inputs_sha256") or {}).get("test")
    if have != want:
        return (f"{data} is not the v1 test split (its test inputs_sha256 is {have}, the benchmark's {want}); "
                "generate it with gi-bench generate --preset v1 --split test, or pass --any-split")
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True, help="the v1 test split (gi-bench generate --split test)")
    p.add_argument("--work", type=Path, required=True, help="folder for the submissions (large; not committed)")
    p.add_argument("--out", type=Path, default=REPO / "perf" / "leaderboard-v1")
    p.add_argument("--max-spp", type=int, default=256, help="path tracing's largest spp in the trade-off (256)")
    p.add_argument("--any-split", action="store_true", help="accept a dataset that is not the official v1 test split")
    p.add_argument("entries", nargs="+", metavar="NAME=MODEL")
    args = p.parse_args(argv)
    entries = _entries(args.entries)
    if not (args.data / "manifest.json").is_file():
        raise SystemExit(f"leaderboard_v1: {args.data} holds no gi-bench dataset (no manifest.json)")
    if not args.any_split and (problem := official_problem(args.data)):
        raise SystemExit(f"leaderboard_v1: {problem}")

    results = args.out / "results"
    results.mkdir(parents=True, exist_ok=True)
    subs = []
    for name, model in entries:
        sub = args.work / "subs" / name
        _gi("evaluate", model, "--data", str(args.data), "--split", "test", "--out", str(sub), "--name", name)
        shutil.copyfile(sub / "results.json", results / f"{name}.json")
        subs.append(str(sub))
    _gi("tradeoff", "--data", str(args.data), "--split", "test", "--out", str(args.out / "tradeoff"),
        "--max-spp", str(args.max_spp), "--repeats", "1", "--overwrite", *subs)
    _gi("leaderboard", *(str(results / f"{n}.json") for n, _ in entries), "--tradeoff", str(args.out / "tradeoff"),
        "--out", str(args.out / "site"), "--overwrite")
    print(f"leaderboard_v1: {len(entries)} entries; page {args.out / 'site' / 'index.html'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
