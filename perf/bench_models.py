"""Reference models: peak memory against scene size, and LTE decoding throughput.

Memory (`--what memory`): for each model / preset / attention kernel / mode, one fresh subprocess
per number of scene points (`gi_bench.benchmark.scaling`: peak RSS of the call minus RSS before
it, on CPU), under a memory limit; a point over the limit is marked ``oom`` and the curve's larger
sizes are skipped. Prints one RESULT line with every point.

Throughput (`--what throughput`): LTE (`--preset`, default tiny) in one process: encoder time per
scene (median of `--repeat`) and decoder queries/s on `--queries` queries (median of `--repeat`),
on a synthetic box scene of `--points` scene points.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine  # noqa: E402


def memory(args) -> None:
    from gi_bench.benchmark.scaling import ScalingSpec, sweep

    overrides = {"attention": args.attention} if args.attention else {}
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    specs = [ScalingSpec(model=args.model, primitives=n, queries=args.queries, mode=args.mode, preset=args.preset,
                         config_overrides=overrides, threads=args.threads) for n in sizes]

    def show(p):
        peak = f"{p.peak_bytes / 2**20:.0f} MiB" if p.peak_bytes is not None else "-"
        secs = f"{p.seconds:.2f} s" if p.seconds is not None else "-"
        print(f"{p.spec.model}/{p.spec.preset} {args.attention or ''} {p.spec.mode} N={p.spec.primitives}: "
              f"{p.status} {peak} {secs} {p.message}", flush=True)

    points = sweep(specs, limit_bytes=int(args.limit_gib * 2**30), on_point=show)
    emit({"what": "memory", "machine": machine(), "model": args.model, "preset": args.preset,
          "attention": args.attention, "mode": args.mode, "queries": args.queries, "limit_gib": args.limit_gib,
          "points": [p.to_dict() for p in points]})


def throughput(args) -> None:
    import torch

    from gi_bench.baselines.registry import build_model
    from gi_bench.benchmark.scaling import synthetic_scene

    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = build_model("lte", preset=args.preset).eval()
    scene, query = synthetic_scene(args.points, args.queries, 0)
    enc_s, dec_s = [], []
    with torch.no_grad():
        model.decode(model.encode(scene), query[:1024])  # warm-up
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            encoded = model.encode(scene)
            t1 = time.perf_counter()
            out = model.decode(encoded, query)
            t2 = time.perf_counter()
            enc_s.append(t1 - t0)
            dec_s.append(t2 - t1)
    assert out.shape == (args.queries, 3)
    emit({"what": "throughput", "machine": machine(), "preset": args.preset, "points": args.points,
          "queries": args.queries, "repeat": args.repeat, "threads": torch.get_num_threads(),
          "encoder_s_median": statistics.median(enc_s), "decoder_s_median": statistics.median(dec_s),
          "queries_per_s": args.queries / statistics.median(dec_s),
          "parameters": sum(p.numel() for p in model.parameters())})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--what", choices=("memory", "throughput"), required=True)
    ap.add_argument("--model", default="lte")
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--attention", default=None, help="RenderFormer kernel: math | efficient")
    ap.add_argument("--mode", choices=("infer", "train"), default="infer")
    ap.add_argument("--sizes", default="16384,65536,262144")
    ap.add_argument("--queries", type=int, default=8192)
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--limit-gib", type=float, default=16.0)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    memory(args) if args.what == "memory" else throughput(args)


if __name__ == "__main__":
    main()
