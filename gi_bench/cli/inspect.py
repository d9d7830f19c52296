"""`gi-bench inspect`: read any USD scene into the canonical frame and summarise it (`gi_bench.usd`)."""

from __future__ import annotations

import argparse

HELP = "read any USD scene into gi-bench's canonical frame and summarise it"
DESCRIPTION = ("Read SCENE (any UsdGeom/UsdPreviewSurface/UsdLux stage, any up axis and units) and print what "
               "gi-bench sees: meshes, triangles, materials, lights, bounds in metres (Z up) and every reader "
               "warning. Exit 1 when --validate finds errors.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE", help="a .usd/.usda/.usdc/.usdz file")
    p.add_argument("--validate", action="store_true", help="also run every pxr.UsdValidation validator")


def run(args: argparse.Namespace) -> int:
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
