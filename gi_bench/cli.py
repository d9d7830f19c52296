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
        "demo", help="generate the tiny preset and print a summary table",
        description="Generate the 'tiny' preset into DIR (resuming when it is already there) and print "
                    "a table of its scenes.",
    )
    _add_generate_args(demo, with_preset=False)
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

    render = sub.add_parser(
        "render", help="render query-point ground truth of any USD scene into one scene folder",
        description="Read SCENE (any USD stage; converted to Z up, metres), sample scene points and query "
                    "points (or take the queries from a Parquet file), render their Mitsuba ground truth and "
                    "write one scene folder into DIR: scene.usdc, scene_points.parquet, queries.parquet, "
                    "ground_truth.parquet, meta.json (and run.json with timings). DIR appears complete or "
                    "not at all.",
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
    render.add_argument("--allow-dark", action="store_true",
                        help="accept a scene without emitters (its ground truth is then all zero)")
    render.add_argument("--overwrite", action="store_true",
                        help="replace DIR when it holds an earlier gi-bench render (nothing else is replaced)")
    render.set_defaults(func=cmd_render)
    return parser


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
    }
    fields.update(overrides)
    return GenerateConfig(**fields)


def cmd_generate(args: argparse.Namespace) -> int:
    from gi_bench.dataset.generate import generate_dataset

    generate_dataset(_generate_config(args))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from gi_bench.dataset.generate import generate_dataset

    report = generate_dataset(_generate_config(args, preset="tiny", num_scenes=None, seed=0))
    print(report.table())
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
    )
    report = render_usd(config)
    print(report.summary_line())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.error("no command given (choose generate, demo, render, publish or inspect)")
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


if __name__ == "__main__":
    sys.exit(main())
