"""The `gi-bench` command line: parse arguments into a config, call one library function.

Kept light at import time (argparse and gi_bench.errors only) so that ``gi-bench --help``
starts fast; numpy, pyarrow and pxr are imported inside the subcommands. Every user error
is one line on stderr, ``gi-bench: error: <problem>; <fix>``, with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gi_bench import __version__
from gi_bench.errors import GiBenchError
from gi_bench.render.backend import RENDER_DEVICES

PROG = "gi-bench"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad command line as one line plus a hint (exit 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{PROG}: error: {message}; run '{self.prog} --help' for usage\n")


def _count(min_value: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < min_value:
            raise argparse.ArgumentTypeError(f"must be at least {min_value}, got {value}")
        return value

    return parse


def _add_render_device_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--render-device", default="auto", choices=RENDER_DEVICES,
                   help="Mitsuba variant of the references: auto (cuda_ad_rgb when a CUDA GPU is usable, else "
                        "llvm_ad_rgb), cpu (llvm_ad_rgb) or cuda (fail without a GPU); default: auto")


def _add_generate_args(p: argparse.ArgumentParser, with_preset: bool) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="dataset folder to write (created if needed)")
    if with_preset:
        p.add_argument("--preset", default="tiny", metavar="P",
                       help="named preset, e.g. tiny or small (default: tiny)")
        p.add_argument("--num-scenes", type=_count(1, "--num-scenes"), default=None, metavar="N",
                       help="number of scenes (default: the preset's)")
        p.add_argument("--seed", type=_count(0, "--seed"), default=0, metavar="S",
                       help="dataset seed (default: 0)")
    p.add_argument("--workers", type=_count(1, "--workers"), default=1, metavar="W",
                   help="worker processes, each single-threaded (default: 1)")
    from gi_bench.dataset.executors import EXECUTORS  # stdlib only at import time

    p.add_argument("--executor", default="local", choices=list(EXECUTORS),
                   help="task backend (default: local); dask runs one Dask task per scene on a local "
                        "cluster of W single-threaded processes, or on --dask-address")
    p.add_argument("--dask-address", default=None, metavar="tcp://HOST:PORT",
                   help="with --executor dask: use the running Dask scheduler at this address (its "
                        "workers must see DIR; --workers is then unused) instead of a local cluster")
    p.add_argument("--no-references", action="store_true",
                   help="skip the Mitsuba ground truth (ground_truth.parquet) of the query points")
    _add_render_device_arg(p)
    p.add_argument("--overwrite", action="store_true",
                   help="regenerate every scene, replacing a gi-bench dataset of another preset or "
                        "seed in DIR (other files are never replaced)")


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog=PROG,
        description="A dataset and benchmark suite for generalizable global illumination.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_ArgumentParser)

    gen = sub.add_parser(
        "generate", help="generate a dataset of procedural indoor scenes (resumable)",
        description="Generate scenes, scene points and query points into DIR. Reruns resume: complete "
                    "scenes are kept, incomplete ones redone.",
    )
    _add_generate_args(gen, with_preset=True)
    gen.set_defaults(func=cmd_generate)

    demo = sub.add_parser(
        "demo", help="the whole journey on the tiny preset: generate, evaluate, score, trade-off, scaling, leaderboard",
        description="Generate the 'tiny' preset with references into DIR/dataset, evaluate the two shipped "
                    "checkpoints and the constant anchor on its test split (DIR/submissions), score them, run the "
                    "path-tracing trade-off (DIR/tradeoff) and a small memory-scaling sweep (DIR/scaling), build "
                    "the leaderboard page (DIR/site/index.html) and print where it is. Each step resumes.",
    )
    demo.add_argument("--out", required=True, metavar="DIR", help="folder for everything the demo writes")
    demo.add_argument("--workers", type=_count(1, "--workers"), default=1, metavar="W",
                      help="worker processes for generating the dataset (default: 1)")
    from gi_bench.dataset.executors import EXECUTORS  # stdlib only at import time

    demo.add_argument("--executor", default="local", choices=list(EXECUTORS), help="dataset task backend (local)")
    demo.add_argument("--dask-address", default=None, metavar="tcp://HOST:PORT",
                      help="with --executor dask: a running Dask scheduler")
    demo.add_argument("--overwrite", action="store_true", help="redo every step instead of resuming")
    demo.set_defaults(func=cmd_demo)

    publish = sub.add_parser(
        "publish", help="copy a dataset without its ground truth (for hidden test splits)",
        description="Copy the dataset DIR to PUBLIC without any ground_truth.parquet; the copy's "
                    "manifest says the ground truth is withheld. DIR is checked in full first.",
    )
    publish.add_argument("dataset", metavar="DIR", help="a dataset written by gi-bench generate")
    publish.add_argument("--out", required=True, metavar="PUBLIC", help="new folder for the public copy")
    publish.set_defaults(func=cmd_publish)

    inspect = sub.add_parser(
        "inspect", help="read any USD scene into gi-bench's canonical frame and summarise it",
        description="Read SCENE (any UsdGeom/UsdPreviewSurface/UsdLux stage, any up axis and units) "
                    "and print what gi-bench sees: meshes, triangles, materials, lights, bounds in "
                    "metres (Z up) and every reader warning. Exit 1 when --validate finds errors.",
    )
    inspect.add_argument("scene", metavar="SCENE", help="a .usd/.usda/.usdc/.usdz file")
    inspect.add_argument("--validate", action="store_true", help="also run every pxr.UsdValidation validator")
    inspect.set_defaults(func=cmd_inspect)

    _add_train_parser(sub)
    _add_export_parser(sub)
    _add_evaluate_parser(sub)
    _add_validate_parser(sub)
    _add_score_parser(sub)
    _add_study_parsers(sub)

    render = sub.add_parser(
        "render", help="render query-point ground truth of any USD scene into one scene folder",
        description="Read SCENE (any USD stage; converted to Z up, metres), sample scene points and query "
                    "points (or take the queries from a Parquet file), render their Mitsuba ground truth and "
                    "write one scene folder into DIR: scene.usdc, scene_points.parquet, queries.parquet, "
                    "ground_truth.parquet, views/ (camera rasters and images), meta.json (and run.json with "
                    "timings). DIR appears complete or not at all.",
    )
    render.add_argument("scene", metavar="SCENE", help="a .usd/.usda/.usdc/.usdz file")
    render.add_argument("--out", required=True, metavar="DIR", help="scene folder to create (must be new or empty)")
    which = render.add_mutually_exclusive_group()
    which.add_argument("--num-queries", type=_count(1, "--num-queries"), default=None, metavar="N",
                       help="query points to sample on the scene's Lambertian surfaces (default: 65536)")
    which.add_argument("--queries", default=None, metavar="FILE.parquet",
                       help="take the query points from this Parquet file: x y z nx ny nz in the canonical frame, "
                            "optional albedo_r albedo_g albedo_b (else read from the scene) and query_id")
    render.add_argument("--scene-points", type=_count(1, "--scene-points"), default=20000, metavar="N",
                        help="scene points to sample (default: 20000)")
    render.add_argument("--target-rel-error", type=_fraction, default=0.02, metavar="E",
                        help="stop sampling a query at this relative standard error (default: 0.02)")
    render.add_argument("--min-spp", type=_count(2, "--min-spp"), default=32, metavar="N",
                        help="samples per query at least (default: 32)")
    render.add_argument("--max-spp", type=_count(2, "--max-spp"), default=4096, metavar="N",
                        help="samples per query at most (default: 4096)")
    render.add_argument("--seed", type=_count(0, "--seed"), default=0, metavar="S",
                        help="seed of the point samples and the renderer (default: 0)")
    render.add_argument("--views", type=_count(0, "--views"), default=1, metavar="K",
                        help="cameras whose pixel rasters become query points with references, EXR/PNG images "
                             "and a path-traced image, under DIR/views/ (default: 1; 0: none)")
    render.add_argument("--resolution", type=_resolution, default=(256, 256), metavar="WxH",
                        help="pixels of each view (default: 256x256)")
    render.add_argument("--pt-spp", type=_count(0, "--pt-spp"), default=64, metavar="N",
                        help="samples per pixel of each view's path-traced (mi.render) image (default: 64; 0: skip)")
    _add_render_device_arg(render)
    render.add_argument("--allow-dark", action="store_true",
                        help="accept a scene without emitters (its ground truth is then all zero)")
    render.add_argument("--overwrite", action="store_true",
                        help="replace DIR when it holds an earlier gi-bench render (nothing else is replaced)")
    render.set_defaults(func=cmd_render)
    return parser


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, _, h = text.strip().lower().partition("x")
        if not (w.strip().isdigit() and h.strip().isdigit()):
            raise ValueError
        width, height = int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 256x256, got {text!r}") from None
    if not (1 <= width <= 8192 and 1 <= height <= 8192):
        raise argparse.ArgumentTypeError(f"width and height must be in [1, 8192], got {text!r}")
    return width, height


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {text}")
    return value


def _generate_config(args: argparse.Namespace, **overrides):
    from gi_bench.dataset.generate import GenerateConfig

    fields = {
        "out": args.out,
        "preset": getattr(args, "preset", "tiny"),
        "num_scenes": getattr(args, "num_scenes", None),
        "seed": getattr(args, "seed", 0),
        "workers": args.workers,
        "overwrite": getattr(args, "overwrite", False),
        "executor": args.executor,
        "dask_address": args.dask_address,
        "references": not getattr(args, "no_references", False),
        "render_device": getattr(args, "render_device", "auto"),
    }
    fields.update(overrides)
    return GenerateConfig(**fields)


def cmd_generate(args: argparse.Namespace) -> int:
    from gi_bench.dataset.generate import generate_dataset

    generate_dataset(_generate_config(args))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.journey import run_demo

    report = run_demo(args.out, workers=args.workers, overwrite=args.overwrite, executor=args.executor,
                      dask_address=args.dask_address)
    print(report.text())
    return 0


def cmd_publish(args: argparse.Namespace) -> int:
    from gi_bench.dataset.publish import publish_dataset

    report = publish_dataset(args.dataset, args.out)
    print(f"published {report.scenes} scenes to {str(report.out)!r}: {report.withheld_files} ground-truth "
          f"files withheld (manifest ground_truth: {report.state})")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    import warnings

    from gi_bench.usd import UsdReadWarning, read_usd, validate_stage

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UsdReadWarning)  # listed below instead
        scene = read_usd(args.scene)
    lo, hi = scene.bounds()
    kinds: dict[str, int] = {}
    for lt in scene.lights:
        kinds[lt.kind] = kinds.get(lt.kind, 0) + 1
    textured = sum(m.face_albedo is not None for m in scene.meshes)
    print(f"scene      {args.scene}")
    print(f"meshes     {len(scene.meshes)} ({textured} with per-face albedo)")
    print(f"triangles  {scene.num_triangles}")
    print(f"materials  {len(scene.materials)} (glossy: {'yes' if scene.any_glossy else 'no'})")
    print(f"lights     {len(scene.lights)}" + (f" ({', '.join(f'{v} {k}' for k, v in sorted(kinds.items()))})"
                                               if kinds else ""))
    print(f"bounds     [{lo[0]:.3f}, {lo[1]:.3f}, {lo[2]:.3f}] .. [{hi[0]:.3f}, {hi[1]:.3f}, {hi[2]:.3f}] m, Z up")
    reader_warnings = scene.metadata.get("reader_warnings", [])
    print(f"warnings   {len(reader_warnings)}")
    for w in reader_warnings:
        print(f"  - {w}")
    if args.validate:
        errors = validate_stage(args.scene)
        print(f"validation {len(errors)} error(s)")
        for e in errors:
            print(f"  - {e}")
        return 1 if errors else 0
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from gi_bench.render.render_usd import RenderConfig, render_usd

    config = RenderConfig(
        scene=args.scene, out=args.out, num_queries=args.num_queries, queries_file=args.queries,
        scene_points=args.scene_points, target_rel_error=args.target_rel_error, min_spp=args.min_spp,
        max_spp=args.max_spp, seed=args.seed, allow_dark=args.allow_dark, overwrite=args.overwrite,
        views=args.views, width=args.resolution[0], height=args.resolution[1], pt_spp=args.pt_spp,
        render_device=args.render_device,
    )
    report = render_usd(config)
    print(report.summary_line())
    return 0



def _number(min_value: float, exclusive: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if value != value or value in (float("inf"), float("-inf")) or value < min_value or \
                (exclusive and value == min_value):
            raise argparse.ArgumentTypeError(f"must be {'>' if exclusive else '>='} {min_value}, got {text}")
        return value

    return parse


def _key_value(text: str) -> tuple[str, object]:
    import json

    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(raw)
    except ValueError:
        return key, raw


def _add_train_parser(sub) -> None:
    p = sub.add_parser(
        "train", help="train a baseline model on a dataset and write a self-describing checkpoint",
        description="Train MODEL on the train split of DIR (loss on log(1+x), AdamW, warm-up + cosine), score the "
                    "val split, and write CKPT (atomically, every --checkpoint-every steps) with a log.csv beside "
                    "it. Under torchrun every process trains on its share of the scenes (DDP).",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="a dataset written by gi-bench generate")
    p.add_argument("--model", required=True, metavar="NAME", help="lte, renderformer or constant")
    p.add_argument("--preset", default=None, metavar="P", help="model preset (default: the model's default)")
    p.add_argument("--config", dest="model_overrides", action="append", type=_key_value, default=[],
                   metavar="KEY=VALUE", help="override one field of the model config (value as JSON); repeatable")
    p.add_argument("--out", required=True, metavar="CKPT", help="checkpoint file to write, e.g. runs/lte/model.pt")
    p.add_argument("--steps", type=_count(1, "--steps"), default=1000, metavar="N", help="optimizer steps (1000)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to train (auto)")
    p.add_argument("--resume", action="store_true", help="continue the run saved in CKPT (bit-exact on CPU)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing CKPT and its log")
    p.add_argument("--seed", type=_count(0, "--seed"), default=0, metavar="S", help="seed (0)")
    p.add_argument("--val-every", type=_count(0, "--val-every"), default=500, metavar="K",
                   help="score the val split every K steps and at the end; 0: never (500)")
    p.add_argument("--val-queries", type=_count(1, "--val-queries"), default=65536, metavar="N",
                   help="queries per val scene at most (a fixed subset; 65536)")
    p.add_argument("--scenes-per-step", type=_count(1, "--scenes-per-step"), default=3, metavar="S",
                   help="scenes per step over all processes (3)")
    p.add_argument("--queries-per-scene", type=_count(1, "--queries-per-scene"), default=8192, metavar="Q",
                   help="query points per scene per step (8192)")
    p.add_argument("--lr", type=_number(0.0, exclusive=True), default=2e-4, help="peak learning rate (2e-4)")
    p.add_argument("--min-lr", type=_number(0.0), default=1e-6, help="final learning rate (1e-6)")
    p.add_argument("--warmup-steps", type=_count(0, "--warmup-steps"), default=None, metavar="N",
                   help="linear warm-up steps (default: 5%% of --steps)")
    p.add_argument("--weight-decay", type=_number(0.0), default=0.01, help="AdamW weight decay (0.01)")
    p.add_argument("--grad-clip", type=_number(0.0), default=1.0, help="max gradient norm; 0: off (1.0)")
    p.add_argument("--checkpoint-every", type=_count(1, "--checkpoint-every"), default=1000, metavar="K",
                   help="write CKPT every K steps (1000)")
    p.add_argument("--log-every", type=_count(1, "--log-every"), default=10, metavar="K",
                   help="log.csv row every K steps (10)")
    p.add_argument("--log-csv", default=None, metavar="FILE", help="log path (default: log.csv beside CKPT)")
    p.add_argument("--stop-after", type=_count(1, "--stop-after"), default=None, metavar="N",
                   help="stop once N steps are done, leaving a resumable CKPT (for time-limited jobs)")
    p.add_argument("--num-workers", type=_count(0, "--num-workers"), default=0, metavar="W",
                   help="data loader worker processes (0)")
    p.add_argument("--no-amp", action="store_true", help="train in fp32 on CUDA too (default: bf16 autocast)")
    p.add_argument("--include-views", action="store_true",
                   help="also draw training queries from the view raster rows (default: surface queries only)")
    p.add_argument("--augment", default="none", choices=["none", "rigid"],
                   help="training-data augmentation: rigid moves each training scene by a random rotation about +Z "
                        "and mirror (irradiance unchanged; validation never augments) (none)")
    p.set_defaults(func=cmd_train)


def _add_export_parser(sub) -> None:
    p = sub.add_parser(
        "export", help="export a checkpoint as a standalone torch.export (or TorchScript) program",
        description="Write the model of CKPT as a program with the signature (scene_points [N,12], query_points "
                    "[M,9]) -> [M,3], N and M dynamic: torch.export when it works, else TorchScript tracing "
                    "(recorded in the file). The file is verified against the checkpoint before it appears.",
    )
    p.add_argument("checkpoint", metavar="CKPT", help="a checkpoint written by gi-bench train")
    p.add_argument("--out", required=True, metavar="FILE", help="program file to write, e.g. model.pt2")
    p.add_argument("--method", default="auto", choices=["auto", "torch.export", "torchscript"],
                   help="exporter (auto: torch.export, falling back to TorchScript)")
    p.add_argument("--overwrite", action="store_true", help="replace FILE if it exists")
    p.set_defaults(func=cmd_export)


def _add_validate_parser(sub) -> None:
    p = sub.add_parser(
        "validate", help="check a submission folder against the standard format (every problem, exit 2 on any)",
        description="Check SUBMISSION_DIR (submission.json + predictions Parquet) against leaderboard_schema/ and, "
                    "with --data, against the dataset's queries: schema, dataset version, missing/extra/duplicate "
                    "rows, NaN/Inf/negative values, dtypes, hashes. Every problem is reported; exit code 2 on any.",
    )
    p.add_argument("submission_dir", metavar="SUBMISSION_DIR")
    p.add_argument("--data", metavar="DIR", default=None, help="the dataset folder the predictions are for")
    p.set_defaults(func=cmd_validate)


def _add_evaluate_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="run a model on a split: time it, measure its memory, write and score a submission",
        description="Run MODEL (a gi-bench checkpoint, a torch.export .pt2 or TorchScript file with the standard "
                    "signature, or the built-in anchors 'constant' and 'oracle') on every scene of the split of DIR. "
                    "Per scene: encoder and decoder wall time (queries decoded in chunks, each view on its own), peak "
                    "memory, device. Writes SUBMISSION_DIR/predictions.parquet + submission.json in the standard "
                    "format and, when the split has ground truth, results.json with a table. Resumable per scene.",
    )
    p.add_argument("model", metavar="MODEL", help="model file, or 'constant' / 'oracle'")
    p.add_argument("--data", required=True, metavar="DIR", help="a dataset written by gi-bench generate")
    p.add_argument("--split", default="val", choices=["train", "val", "test"], help="split to run (default: val)")
    p.add_argument("--out", required=True, metavar="SUBMISSION_DIR", help="folder for the submission (new or empty)")
    p.add_argument("--device", default="cpu", metavar="cpu|cuda", help="where to run the model (default: cpu)")
    p.add_argument("--name", default=None, help="method name on the leaderboard (default: the model's)")
    p.add_argument("--version", dest="model_version", default=None, help="model version (default: file sha256 prefix)")
    p.add_argument("--batch-queries", type=_count(1, "--batch-queries"), default=65536, metavar="K",
                   help="queries decoded per call (default: 65536)")
    p.add_argument("--constant-value", type=_number(0.0), default=1.0, metavar="E",
                   help="irradiance of the built-in constant model, W/m^2 (default: 1)")
    p.add_argument("--no-score", action="store_true", help="write the submission only, even when there is ground truth")
    p.add_argument("--no-images", action="store_true", help="score without writing the per-view PNGs")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier evaluation in SUBMISSION_DIR")
    p.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.evaluate import EvaluateConfig, run_evaluate

    report = run_evaluate(EvaluateConfig(
        model=args.model, data=args.data, out=args.out, split=args.split, device=args.device, name=args.name,
        version=args.model_version, batch_queries=args.batch_queries, constant_value=args.constant_value,
        overwrite=args.overwrite, score=not args.no_score, images=not args.no_images))
    if report.table:
        print(report.table)
    print(report.summary_line())
    return 0


def _add_score_parser(sub) -> None:
    p = sub.add_parser(
        "score", help="score a valid submission against a dataset's ground truth (writes results.json)",
        description="Validate SUBMISSION_DIR against DIR, then score it: query metrics on the surface queries and "
                    "image metrics on the views, each with the noise floor of the references; per scene and the "
                    "mean over scenes. Writes OUT (results.json) and, unless --no-images, per-view PNGs beside it.",
    )
    p.add_argument("submission_dir", metavar="SUBMISSION_DIR")
    p.add_argument("--data", required=True, metavar="DIR", help="the dataset, with its ground truth")
    p.add_argument("--out", required=True, metavar="RESULTS.json", help="results file to write")
    p.add_argument("--no-images", action="store_true", help="do not write the per-view PNGs")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=cmd_score)


def cmd_score(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.score import ScoreConfig, score_submission

    report = score_submission(ScoreConfig(submission=args.submission_dir, data=args.data, out=args.out,
                                          images=not args.no_images, overwrite=args.overwrite))
    print(report.table())
    print(report.summary_line())
    return 0


def _add_study_parsers(sub) -> None:
    """The leaderboard, run-time-vs-error and memory-scaling commands (their modules import only the stdlib at the
    top, so adding their parsers keeps start-up fast)."""
    from gi_bench.benchmark import leaderboard, scaling, stress, tradeoff

    leaderboard.add_parser(sub)
    tradeoff.add_parser(sub)
    scaling.add_parser(sub)
    stress.add_parser(sub)


def cmd_validate(args: argparse.Namespace) -> int:
    from gi_bench.benchmark.submission import validate_main

    return validate_main([args.submission_dir, *(["--data", args.data] if args.data else [])])


def cmd_train(args: argparse.Namespace) -> int:
    import shlex

    from gi_bench.baselines.train import TrainConfig, detect_distributed, train

    argv = getattr(args, "argv", None) or sys.argv[1:]
    config = TrainConfig(
        data=args.data, model=args.model, out=args.out, preset=args.preset,
        model_overrides=dict(args.model_overrides), steps=args.steps, lr=args.lr, min_lr=args.min_lr,
        warmup_steps=args.warmup_steps, weight_decay=args.weight_decay, grad_clip=args.grad_clip,
        scenes_per_step=args.scenes_per_step, queries_per_scene=args.queries_per_scene,
        val_every=args.val_every, val_queries_per_scene=args.val_queries, checkpoint_every=args.checkpoint_every,
        log_every=args.log_every, seed=args.seed, device=args.device, amp=not args.no_amp, resume=args.resume,
        overwrite=args.overwrite, stop_after=args.stop_after, num_workers=args.num_workers, log_csv=args.log_csv,
        include_views=args.include_views, augment=args.augment,
        command=shlex.join([PROG, *argv]),
    )
    dist_info = detect_distributed()
    result = train(config, dist_info)
    if dist_info.is_main:
        print(result.summary_line())
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from gi_bench.baselines.export import export_model

    report = export_model(args.checkpoint, args.out, method=args.method, overwrite=args.overwrite)
    print(report.summary_line())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # recorded by `train`
    if args.command is None:
        parser.error("no command given (choose generate, demo, render, publish, inspect, train, export, evaluate, "
                     "validate, score, leaderboard, tradeoff, scaling or stress)")
    try:
        return args.func(args)
    except GiBenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `gi-bench inspect X | head`: the reader left, nothing to report
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # disk full, read-only or forbidden output: one line naming the folder and the fix
        import errno
        from pathlib import Path

        text = str(exc)
        code = exc.errno
        if code is None:  # pyarrow / PIL errors may carry the reason only in their message
            code = next((c for c, words in ((errno.ENOSPC, "No space left"), (errno.EDQUOT, "quota exceeded"),
                                            (errno.EROFS, "Read-only file system"),
                                            (errno.EACCES, "Permission denied")) if words in text), None)
        if code not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM):
            raise
        where = exc.filename or getattr(args, "out", None)
        if where is None:
            folder = "the output folder"
        else:
            path = Path(where).absolute()
            while path.name.startswith(".") and path.parent != path:  # scratch names: name their folder
                path = path.parent
            folder = repr(str(path if path.is_dir() else path.parent))
        if code in (errno.ENOSPC, errno.EDQUOT):
            message = (f"no space left on the device holding {folder}; free space there (or choose another --out) "
                       "and rerun the same command (finished work is kept)")
        elif code == errno.EROFS:
            message = (f"{folder} is on a read-only file system; remount it read-write or choose another --out, "
                       "and rerun the same command")
        else:
            message = (f"permission denied writing in {folder}; make it writable or choose another --out, and rerun "
                       "the same command")
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # a local worker process killed (OOM killer, kill -9): one line, not a traceback
        from concurrent.futures import BrokenExecutor

        if not isinstance(exc, BrokenExecutor):
            raise
        print(f"{PROG}: error: a worker process died before finishing its task (killed, e.g. by the out-of-memory "
              "killer); rerun the same command to resume (finished work is kept), with fewer --workers if memory "
              "ran out", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
