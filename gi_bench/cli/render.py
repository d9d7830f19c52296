"""`gi-bench render`: the query-point ground truth of any USD, glTF, OBJ or PLY scene as one scene folder
(`gi_bench.pipeline`)."""

from __future__ import annotations

import argparse

from gi_bench.cli.args import (
    add_render_device_arg,
    add_subdivision_level_arg,
    config_from_args,
    count,
    fraction,
    resolution,
)

HELP = "render query-point ground truth of any USD, glTF, OBJ or PLY scene into one scene folder"
DESCRIPTION = ("Read SCENE (any USD stage, or a glTF 2.0, Wavefront OBJ + MTL or PLY file, chosen by its extension; "
               "converted to Z up, metres), sample scene points and query points (or "
               "take the queries from a Parquet file), render their Mitsuba ground truth and write one scene folder "
               "into DIR: scene.usdc, scene_points.parquet, queries.parquet, ground_truth.parquet, views/ (camera "
               "rasters and images), meta.json (and run.json with timings). DIR appears complete or not at all.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE", help="a .usd/.usda/.usdc/.usdz, .gltf/.glb, .obj or .ply file")
    p.add_argument("--out", required=True, metavar="DIR", help="scene folder to create (must be new or empty)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--num-queries", type=count(1, "--num-queries"), default=None, metavar="N",
                       help="query points to sample on the scene's surfaces (default: 65536)")
    which.add_argument("--queries", default=None, metavar="FILE.parquet",
                       help="take the query points from this Parquet file: x y z nx ny nz in the canonical frame, "
                            "optional albedo_r albedo_g albedo_b (else read from the scene) and query_id")
    p.add_argument("--scene-points", type=count(1, "--scene-points"), default=20000, metavar="N",
                   help="scene points to sample (default: 20000)")
    p.add_argument("--target-rel-error", type=fraction, default=0.02, metavar="E",
                   help="stop sampling a query at this relative standard error (default: 0.02)")
    p.add_argument("--min-spp", type=count(2, "--min-spp"), default=32, metavar="N",
                   help="samples per query at least (default: 32)")
    p.add_argument("--max-spp", type=count(2, "--max-spp"), default=4096, metavar="N",
                   help="samples per query at most (default: 4096)")
    p.add_argument("--seed", type=count(0, "--seed"), default=0, metavar="S",
                   help="seed of the point samples and the renderer (default: 0)")
    p.add_argument("--views", type=count(0, "--views"), default=1, metavar="K",
                   help="cameras whose pixel rasters become query points with references, EXR/PNG images "
                        "and a path-traced image, under DIR/views/ (default: 1; 0: none)")
    p.add_argument("--resolution", type=resolution, default=(256, 256), metavar="WxH",
                   help="pixels of each view (default: 256x256)")
    p.add_argument("--pt-spp", type=count(0, "--pt-spp"), default=64, metavar="N",
                   help="samples per pixel of each view's path-traced (mi.render) image (default: 64; 0: skip)")
    add_render_device_arg(p)
    add_subdivision_level_arg(p)
    p.add_argument("--lambertian-only", action="store_true",
                   help="sample query points and view pixels on Lambertian surfaces only and drop any query on "
                        "another surface (default: every surface; non-Lambertian ones are estimated by the "
                        "BSDF-independent gather estimator)")
    p.add_argument("--stage-cameras", action=argparse.BooleanOptionalAction, default=True,
                   help="render the first views from the stage's own UsdGeom.Camera prims, before any placed "
                        "camera (default: on)")
    p.add_argument("--allow-dark", action="store_true",
                   help="accept a scene without emitters (its ground truth is then all zero)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace DIR when it holds an earlier gi-bench render (nothing else is replaced)")


def from_args(args: argparse.Namespace):
    from gi_bench.pipeline.render_usd import RenderConfig
    from gi_bench.usd import DEFAULT_SUBDIVISION_LEVEL

    level = DEFAULT_SUBDIVISION_LEVEL if args.subdivision_level is None else args.subdivision_level
    return config_from_args(RenderConfig, args, queries_file=args.queries, width=args.resolution[0],
                            height=args.resolution[1], subdivision_level=level)


def run(args: argparse.Namespace) -> int:
    from gi_bench.pipeline.render_usd import render_usd

    report = render_usd(from_args(args))
    print(report.summary_line())
    return 0
