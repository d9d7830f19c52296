"""`gi-bench inspect`: read a USD, glTF, OBJ or PLY scene into the canonical frame and summarise it
(`gi_bench.pipeline.scene_files`)."""

from __future__ import annotations

import argparse

from gi_bench.cli.args import add_subdivision_level_arg

HELP = "read any USD, glTF, OBJ or PLY scene into gi-bench's canonical frame and summarise it"
DESCRIPTION = ("Read SCENE (any UsdGeom/UsdPreviewSurface/UsdLux stage, any up axis and units; or a glTF 2.0, "
               "Wavefront OBJ + MTL or PLY file, chosen by its extension) and print what gi-bench sees: meshes, "
               "triangles, materials, lights, bounds in metres (Z up) and every reader warning. Exit 1 when "
               "--validate finds errors.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", metavar="SCENE", help="a .usd/.usda/.usdc/.usdz, .gltf/.glb, .obj or .ply file")
    p.add_argument("--validate", action="store_true",
                   help="also run every pxr.UsdValidation validator (USD files only)")
    add_subdivision_level_arg(p)


def run(args: argparse.Namespace) -> int:
    from gi_bench.pipeline.scene_files import is_usd_file, read_scene_file

    level = {} if args.subdivision_level is None else {"subdivision_level": args.subdivision_level}
    scene = read_scene_file(args.scene, emit_warnings=False, **level)  # the warnings are listed below instead
    lo, hi = scene.bounds()
    kinds: dict[str, int] = {}
    for lt in scene.lights:
        kinds[lt.kind] = kinds.get(lt.kind, 0) + 1
    textured = sum(m.face_albedo is not None for m in scene.meshes)
    print(f"scene      {args.scene}")
    if not is_usd_file(args.scene):
        print(f"format     {scene.metadata['source_format']}, {scene.metadata['source_up_axis']} up, metres "
              "(read as Z up)")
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
        if not is_usd_file(args.scene):
            print("validation skipped (--validate checks USD stages only)")
            return 0
        from gi_bench.usd import validate_stage

        errors = validate_stage(args.scene)
        print(f"validation {len(errors)} error(s)")
        for e in errors:
            print(f"  - {e}")
        return 1 if errors else 0
    return 0
