"""Where one CPU training step of a baseline goes: data loading, neighbour search, attention, backward.

    python perf/profile_train_step.py --data DIR [--model lte] [--preset tiny] [--steps 8] [--threads 2]
                                      [--scenes-per-step 3] [--queries-per-scene 8192] [--json FILE]

Runs `--steps` training steps (after one untimed warm-up step) with exactly the data path and loss of
`gi-bench train` (`TrainBatches` on the train split of DIR, the relative log-L2 loss, AdamW) and times each
phase of every step with wall clocks:

- ``data``: `TrainBatches.batch(step)`, the scenes read from disk (the scene cache is cleared before every step, as
  on a 2,000-scene split where a scene is almost never read twice in a row);
- ``forward``: the model on each scene; for ``lte`` split by forward hooks into ``grouping`` (centre sampling,
  k-nearest neighbours and the set-abstraction MLPs), ``encoder`` (the PTv3 U-Net: serialization, patch attention)
  and ``decoder`` (query neighbours and the vector cross-attention);
- ``backward`` and ``optimizer``.

A `torch.profiler` pass over two further steps splits the operators' CPU time into neighbour search
(``gi_bench::knn``), the other index operators (``gi_bench::*``: centre sampling, serialization, patches), attention
(``scaled_dot_product_attention`` and its backward), each with its children, and everything else, so the phases can
be read as what they cost.
Prints medians (ms per step) and steps/s, and with ``--json`` writes them to FILE. Timings are of this machine and
its load: compare runs side by side (perf/RESULTS.md).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections import defaultdict
from pathlib import Path


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


class PhaseTimer:
    """Wall-clock seconds per named phase, accumulated over one step."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self._open: dict[str, float] = {}

    def start(self, name: str) -> None:
        self._open[name] = time.perf_counter()

    def stop(self, name: str) -> None:
        self.totals[name] += time.perf_counter() - self._open.pop(name)


def _hook_modules(model, timer: PhaseTimer) -> list:
    """Forward hooks timing the lte model's grouping stages, U-Net and decoder (none for other models)."""
    handles = []
    parts = {"grouping": getattr(model, "grouping", None), "encoder": getattr(model, "encoder", None),
             "decoder": getattr(model, "decoder", None)}
    for name, module in parts.items():
        if module is None or not hasattr(module, "register_forward_pre_hook"):
            continue
        if name == "grouping":  # a ModuleList: time its stages together
            stages = list(module)
            handles.append(stages[0].register_forward_pre_hook(lambda *_a, n=name: timer.start(n)))
            handles.append(stages[-1].register_forward_hook(lambda *_a, n=name: timer.stop(n)))
        else:
            handles.append(module.register_forward_pre_hook(lambda *_a, n=name: timer.start(n)))
            handles.append(module.register_forward_hook(lambda *_a, n=name: timer.stop(n)))
    return handles


def _op_group(name: str) -> str:
    if name.startswith("gi_bench::knn"):
        return "neighbour search (gi_bench::knn)"
    if name.startswith("gi_bench::"):
        return "other index operators (gi_bench::*)"
    if "scaled_dot_product" in name or "flash_attention" in name or "_efficient_attention" in name:
        return "attention (scaled_dot_product_attention, forward and backward)"
    if name.startswith("autograd::engine"):
        return "autograd engine wrappers"
    return "other operators"


def profile(data: str, model_name: str, preset: str | None, steps: int, scenes_per_step: int,
            queries_per_scene: int, threads: int, seed: int = 0, overrides: dict | None = None) -> dict:
    import torch

    from gi_bench.baselines.losses import relative_l2_log_loss
    from gi_bench.baselines.registry import build_model, make_config
    from gi_bench.dataset.torch_data import TrainBatches, open_split

    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    info = open_split(data, "train")
    batches = TrainBatches(data, "train", scenes_per_step, queries_per_scene, seed, 0, 1, 4, info=info)
    model = build_model(model_name, config=make_config(model_name, preset, overrides or {}))
    model.train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=2e-4, weight_decay=0.01)
    timer = PhaseTimer()
    handles = _hook_modules(model, timer)

    def one_step(step: int) -> dict[str, float]:
        timer.totals.clear()
        batches._cache._items.clear()  # every scene read from disk, as on a large split
        t = time.perf_counter()
        batch = batches.batch(step)
        timer.totals["data"] = time.perf_counter() - t
        optimizer.zero_grad(set_to_none=True)
        for sb in batch:
            t = time.perf_counter()
            pred = model(sb.scene_points, sb.queries)
            loss = relative_l2_log_loss(pred.float(), sb.target)
            timer.totals["forward"] += time.perf_counter() - t
            t = time.perf_counter()
            (loss / len(batch)).backward()
            timer.totals["backward"] += time.perf_counter() - t
        t = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        timer.totals["optimizer"] = time.perf_counter() - t
        out = dict(timer.totals)
        out["step"] = sum(out[k] for k in ("data", "forward", "backward", "optimizer"))
        return out

    one_step(0)  # warm-up: first-call allocations and kernel selection
    rows = [one_step(1 + i) for i in range(steps)]
    for h in handles:
        h.remove()

    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
        for i in range(2):
            one_step(1 + steps + i)
    # Named groups take their operators' inclusive time (children included: the distance products and top-k of a
    # neighbour search, the matmuls and softmax of attention); the rest is every other operator's own time.
    total_self = sum(ev.self_cpu_time_total for ev in prof.key_averages()) / 1000.0 / 2
    groups: dict[str, float] = defaultdict(float)
    top = []
    for ev in prof.key_averages():
        group = _op_group(ev.key)
        if group not in ("other operators", "autograd engine wrappers"):
            groups[group] += ev.cpu_time_total / 1000.0 / 2  # per step
        top.append((ev.self_cpu_time_total / 1000.0 / 2, ev.key))
    groups["everything else (own time of the other operators)"] = max(0.0, total_self - sum(groups.values()))
    top.sort(reverse=True)

    phases = sorted({k for r in rows for k in r})
    median = {k: statistics.median(r.get(k, 0.0) for r in rows) * 1000.0 for k in phases}
    params = sum(p.numel() for p in model.parameters())
    return {
        "model": model_name, "preset": preset, "parameters": params, "dataset": str(data),
        "train_scenes": len(info.scene_ids), "steps_timed": steps, "scenes_per_step": scenes_per_step,
        "queries_per_scene": queries_per_scene, "threads": threads, "torch": torch.__version__,
        "cpu": _cpu_name(), "median_ms": {k: round(v, 1) for k, v in median.items()},
        "steps_per_s": round(1000.0 / median["step"], 4),
        "profiler_self_ms_per_step": {k: round(v, 1) for k, v in sorted(groups.items(), key=lambda x: -x[1])},
        "profiler_self_share": {k: round(v / total_self, 3) for k, v in groups.items()} if total_self else {},
        "top_operators_ms_per_step": [[name, round(ms, 1)] for ms, name in top[:15]],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="a dataset folder with a train split")
    p.add_argument("--model", default="lte")
    p.add_argument("--preset", default="tiny")
    p.add_argument("--config", action="append", default=[], metavar="KEY=JSON", help="model config override")
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--scenes-per-step", type=int, default=3)
    p.add_argument("--queries-per-scene", type=int, default=8192)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--knn", choices=["auto", "torch"], default="auto",
                   help="auto: the model's CPU neighbour search (a k-d tree above a size); torch: the torch-only "
                        "searches (brute force / hash grid) it replaced, for a before/after comparison")
    p.add_argument("--json", default=None, help="also write the figures to this file")
    args = p.parse_args(argv)
    if args.knn == "torch":
        from gi_bench.baselines.lte import kernels

        kernels.KDTREE_ON_CPU = False
    overrides = {}
    for item in args.config:
        key, _, value = item.partition("=")
        overrides[key] = json.loads(value)
    result = profile(args.data, args.model, args.preset, args.steps, args.scenes_per_step, args.queries_per_scene,
                     args.threads, overrides=overrides)
    result["knn"] = args.knn
    print(f"{result['model']} ({result['preset']}, {result['parameters']:,} parameters), "
          f"{result['scenes_per_step']} scenes x {result['queries_per_scene']} queries per step, "
          f"{result['threads']} threads, knn {args.knn}, {result['cpu']}")
    for k, v in sorted(result["median_ms"].items(), key=lambda x: -x[1]):
        print(f"  {k:<10} {v:9.1f} ms (median of {result['steps_timed']} steps)")
    print(f"  steps/s    {result['steps_per_s']:.3f}")
    print("  operators' own CPU time per step (torch.profiler):")
    for k, v in result["profiler_self_ms_per_step"].items():
        print(f"    {k:<62} {v:9.1f} ms ({result['profiler_self_share'][k]:.0%})")
    for name, ms in result["top_operators_ms_per_step"][:10]:
        print(f"      {name:<60} {ms:9.1f} ms")
    if args.json:
        from gi_bench.files import atomic_write_text

        atomic_write_text(Path(args.json), json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
