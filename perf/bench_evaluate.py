"""Evaluation overhead of `gi-bench evaluate` over the model's own inference (issue 5 target: <= 10 %).

On the test split of a tiny dataset (made here unless --data is given), with a model file (default: the
shipped LTE checkpoint), single-threaded:

- model inference: what any user of the model must spend — loading the checkpoint (`load_checkpoint`)
  and running it in this process on scene tensors already in memory: `encode` once and `decode` over all
  queries in the chunks evaluate uses (its own `run_scene`);
- evaluate: the whole `run_evaluate` call without scoring (model loading, reading the scene files,
  memory measurement, writing the partial and final predictions, submission.json, validating it);

overhead = evaluate / inference - 1, both medians over --repeat runs, measured alternately.

    .venv/bin/python perf/bench_evaluate.py [--data DIR] [--model checkpoints/lte-tiny/model.pt] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import emit, machine, single_thread  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=None)
    ap.add_argument("--model", default=str(HERE.parent / "checkpoints" / "lte-tiny" / "model.pt"))
    ap.add_argument("--split", default="test")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    single_thread()
    import torch

    torch.set_num_threads(1)
    from gi_bench.baselines.checkpoint import load_checkpoint
    from gi_bench.benchmark.evaluate import (
        DEFAULT_BATCH_QUERIES,
        EvaluateConfig,
        _load_scene,
        _ModuleRunner,
        run_evaluate,
        run_scene,
    )
    from gi_bench.dataset.torch_data import open_split

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "tiny"
        if not args.data:
            from gi_bench.pipeline.generate import GenerateConfig, generate_dataset

            generate_dataset(GenerateConfig(out=data, preset="tiny", seed=0))
        info = open_split(data, args.split, require_ground_truth=False)
        device = torch.device("cpu")
        def load():
            runner = _ModuleRunner.__new__(_ModuleRunner)
            runner.module, _ = load_checkpoint(args.model)
            runner.device = device
            return runner

        scenes = [_load_scene(data, sid, device) for sid in info.scene_ids]
        run_scene(load(), scenes[0], device, DEFAULT_BATCH_QUERIES)  # warm-up (allocator, first-call costs)
        bare, full = [], []
        for k in range(args.repeat):
            t0 = time.perf_counter()
            runner = load()
            for scene in scenes:
                run_scene(runner, scene, device, DEFAULT_BATCH_QUERIES)
            bare.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run_evaluate(EvaluateConfig(model=args.model, data=data, out=Path(tmp) / f"sub{k}", split=args.split,
                                        score=False, progress=False))
            full.append(time.perf_counter() - t0)
        b, f = statistics.median(bare), statistics.median(full)
        queries = sum(len(s.query_id) for s in scenes)
        result = {"bench": "evaluate_overhead", "machine": machine(), "model": Path(args.model).parent.name,
                  "split": args.split, "scenes": len(scenes), "queries": queries, "repeat": args.repeat,
                  "inference_s": b, "evaluate_s": f, "overhead": f / b - 1.0,
                  "inference_all_s": bare, "evaluate_all_s": full}
        print(f"{len(scenes)} scene(s), {queries} queries: model inference {b:.3f} s, evaluate {f:.3f} s "
              f"-> overhead {100 * (f / b - 1):.1f} % (medians of {args.repeat})")
        emit(result)


if __name__ == "__main__":
    main()
