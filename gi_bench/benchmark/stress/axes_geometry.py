"""Stress axis `degenerate_geometry`: references of a USD room whose floor carries the defects real assets have.

The scene: a closed 4 × 3 × 2.5 m box room (grey Lambertian, albedo 0.5, faces wound towards the inside)
lit by a 1 × 1 m UsdLux RectLight under the ceiling, written with `pxr` the way a third-party tool
would, then put through the same path as ``gi-bench render`` (`gi_bench.pipeline.render_usd`: USD reader,
Mitsuba conversion, query sampling, probe check, estimator). Variants of the floor mesh:

- ``zero_area``: extra faces with three collinear corners and with a repeated corner index;
- ``sliver``: an extra 2 m × 1e-7 m triangle lying in the floor;
- ``duplicate_vertices``: every floor corner stored four times (unwelded, duplicated points);
- ``coincident_faces``: a second, identical floor mesh at the same height (z-fighting);
- ``flipped_floor``: the floor's winding reversed, so its normal points out of the room — the defect
  behind the black regions of a published dataset;
- ``flipped_room``: every face of the room reversed.

Two query sets per variant: the same fixed 300 points with correct (inward) normals on the floor, a
wall and the ceiling (``fixed``), and points sampled on the variant's own surfaces (``sampled``, their
normals taken from the possibly flipped faces).

Checks (a reference that is emitted must be right; a wrong one must be rejected, never emitted):

- every output finite (references, standard errors);
- ``black``: no kept query has a zero reference — in a closed lit room every surface point facing the
  inside sees the light, directly or by interreflection, so an exactly zero value means the point was
  estimated from the wrong side;
- ``agreement`` (fixed queries, variants that describe the same physical room): each kept query's
  reference against the baseline room's at the same point, as ``|E - E_base| / sqrt(σ² + σ_base²)``;
  the fraction above 4 must stay below 1 % (a correct estimator exceeds 4 standard deviations in
  ~6e-5 of cases; 1 % leaves room for the heavy tails of a few points near the light's edge), and
  the mean relative difference below 5 %;
- ``kept``: how many fixed queries survived; on a flipped face they must be rejected (the estimator sees
  its front from outside the room). The flipped variants are a different physical room — a single-sided
  face is black from behind in Mitsuba as in USD (``doubleSided`` false), so the flipped floor absorbs the
  light that reaches it — and their other surfaces are not compared with the baseline;
- ``wrong side`` (sampled queries on flipped variants): a point sampled on a flipped face has its normal
  pointing out of the room, into empty space; it must be rejected, never kept with a black reference.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gi_bench.benchmark.stress.checks import Check, StressContext, check
from gi_bench.dataset.align import align_query_ids
from gi_bench.pipeline.render_usd import RenderConfig, render_usd

AXIS = "degenerate_geometry"
ROOM = (4.0, 3.0, 2.5)
ALBEDO = 0.5
LIGHT_INTENSITY = 30.0
VARIANTS = ("baseline", "zero_area", "sliver", "duplicate_vertices", "coincident_faces", "flipped_floor",
            "flipped_room")
Z_LIMIT = 4.0  # standard deviations
Z_FRACTION_TOL = 0.01
MEAN_REL_TOL = 0.05


def _quad(p0, p1, p2, p3) -> tuple[list, list[int]]:
    """Points and two triangles (counter-clockwise as listed) of a quad."""
    return [p0, p1, p2, p3], [0, 1, 2, 0, 2, 3]


def _room_faces() -> dict[str, tuple[list, list[int]]]:
    """{name: (points, triangle indices)}, each wound towards the inside of the room."""
    x, y, z = ROOM
    return {
        "floor": _quad((0, 0, 0), (x, 0, 0), (x, y, 0), (0, y, 0)),  # normal +z
        "ceiling": _quad((0, 0, z), (0, y, z), (x, y, z), (x, 0, z)),  # normal -z
        "wall_x0": _quad((0, 0, 0), (0, y, 0), (0, y, z), (0, 0, z)),  # normal +x
        "wall_x1": _quad((x, 0, 0), (x, 0, z), (x, y, z), (x, y, 0)),  # normal -x
        "wall_y0": _quad((0, 0, 0), (0, 0, z), (x, 0, z), (x, 0, 0)),  # normal +y
        "wall_y1": _quad((0, y, 0), (x, y, 0), (x, y, z), (0, y, z)),  # normal -y
    }


def _flip(indices: list[int]) -> list[int]:
    out = list(indices)
    for k in range(0, len(out), 3):
        out[k + 1], out[k + 2] = out[k + 2], out[k + 1]
    return out


def _variant_meshes(variant: str) -> dict[str, tuple[list, list[int]]]:
    faces = _room_faces()
    pts, idx = faces["floor"]
    if variant == "zero_area":
        pts = pts + [(1.0, 1.0, 0.0), (2.0, 1.0, 0.0), (3.0, 1.0, 0.0)]  # collinear
        idx = idx + [4, 5, 6, 0, 0, 1]  # collinear corners; a repeated index
    elif variant == "sliver":
        pts = pts + [(0.5, 1.5, 0.0), (2.5, 1.5, 0.0), (2.5, 1.5 + 1e-7, 0.0)]
        idx = idx + [4, 5, 6]
    elif variant == "duplicate_vertices":
        pts = [p for p in pts for _ in range(4)]
        idx = [4 * i + (k % 4) for k, i in enumerate(idx)]
    elif variant == "flipped_floor":
        idx = _flip(idx)
    faces["floor"] = (pts, idx)
    if variant == "coincident_faces":
        faces["floor_copy"] = _room_faces()["floor"]
    if variant == "flipped_room":
        faces = {k: (p, _flip(i)) for k, (p, i) in faces.items()}
    return faces


def write_room_usd(path: Path, variant: str) -> Path:
    """Author the variant as a USD stage with plain `pxr` calls (Z up, metres, UsdPreviewSurface, UsdLux)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Room")
    stage.SetDefaultPrim(root.GetPrim())
    material = UsdShade.Material.Define(stage, "/Room/Looks/Grey")
    shader = UsdShade.Shader.Define(stage, "/Room/Looks/Grey/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(ALBEDO, ALBEDO, ALBEDO))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    for name, (pts, idx) in _variant_meshes(variant).items():
        mesh = UsdGeom.Mesh.Define(stage, f"/Room/{name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in pts]))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * (len(idx) // 3)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in idx]))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    light = UsdLux.RectLight.Define(stage, "/Room/Light")
    light.CreateWidthAttr(1.0)
    light.CreateHeightAttr(1.0)
    light.CreateIntensityAttr(LIGHT_INTENSITY)
    UsdGeom.Xformable(light).AddTranslateOp().Set(Gf.Vec3d(ROOM[0] / 2, ROOM[1] / 2, ROOM[2] - 0.01))
    stage.GetRootLayer().Save()
    return path


def fixed_queries(path: Path, per_face: int, rng: np.random.Generator) -> Path:
    """`per_face` points each on the floor (+z), the x = 0 wall (+x) and the ceiling (-z, away from the
    light), 5 cm from every edge, as a queries Parquet file for ``render_usd(queries_file=...)``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    x, y, z = ROOM
    m = 0.05
    floor = np.column_stack([rng.uniform(m, x - m, per_face), rng.uniform(m, y - m, per_face), np.zeros(per_face)])
    wall = np.column_stack([np.zeros(per_face), rng.uniform(m, y - m, per_face), rng.uniform(m, z - m, per_face)])
    ceiling = np.column_stack([rng.uniform(m, 1.2, per_face), rng.uniform(m, y - m, per_face), np.full(per_face, z)])
    p = np.concatenate([floor, wall, ceiling])
    n = np.concatenate([np.tile((0, 0, 1.0), (per_face, 1)), np.tile((1.0, 0, 0), (per_face, 1)),
                        np.tile((0, 0, -1.0), (per_face, 1))])
    cols = {k: pa.array(v.astype(np.float32)) for k, v in zip(("x", "y", "z", "nx", "ny", "nz"),
                                                               np.concatenate([p, n], 1).T, strict=True)}
    cols["query_id"] = pa.array(np.arange(len(p), dtype=np.uint32))
    pq.write_table(pa.table(cols), path)
    return path


def _render(ctx: StressContext, usd: Path, name: str, queries: Path | None, n_sampled: int):
    from gi_bench.dataset.io import read_ground_truth, read_queries

    out = ctx.scratch / "geometry" / name
    report = render_usd(RenderConfig(scene=usd, out=out, queries_file=queries,
                                     num_queries=None if queries else n_sampled, scene_points=2000,
                                     target_rel_error=0.1 if ctx.quick else 0.03, min_spp=32,
                                     max_spp=256 if ctx.quick else 2048, seed=ctx.seed, views=0, pt_spp=0))
    qid, q = read_queries(out / "queries.parquet")
    gt = read_ground_truth(out / "ground_truth.parquet")
    pos = align_query_ids(gt["query_id"], qid)
    return report, qid, q, gt["irradiance"][pos].astype(np.float64), gt["stderr"][pos].astype(np.float64)


def degenerate_geometry(ctx: StressContext):
    per_face = 40 if ctx.quick else 200
    rng = np.random.default_rng([ctx.seed, 6])
    folder = ctx.scratch / "geometry"
    folder.mkdir(parents=True, exist_ok=True)
    queries = fixed_queries(folder / "queries.parquet", per_face, rng)
    base = None
    for variant in VARIANTS:
        usd = write_room_usd(folder / f"{variant}.usda", variant)
        for mode in ("fixed", "sampled"):
            if ctx.quick and mode == "sampled" and variant not in ("baseline", "flipped_floor", "flipped_room"):
                continue
            case = f"{variant} / {mode} queries"
            try:
                report, qid, q, e, s = _render(ctx, usd, f"{variant}-{mode}", queries if mode == "fixed" else None,
                                               3 * per_face)
            except Exception as exc:  # noqa: BLE001 - a refusal with a clear error is an outcome, recorded
                from gi_bench.errors import GiBenchError

                clear = isinstance(exc, GiBenchError)
                yield check(AXIS, case, "reference", "render refused the scene" if clear else "render crashed",
                            None, finite=clear, passed=clear and variant == "flipped_room",
                            note=str(exc).splitlines()[0][:300])
                continue
            yield from _checks(case, variant, mode, report, qid, q, e, s, base, per_face)
            if variant == "baseline" and mode == "fixed":
                base = (qid, e, s)


def _checks(case, variant, mode, report, qid, q, e, s, base, per_face) -> list[Check]:
    out = []
    finite = bool(np.isfinite(e).all() and np.isfinite(s).all())
    dropped = {k: v for k, v in report.dropped.items() if v}
    out.append(check(AXIS, case, "reference", "queries kept of those given", len(qid), None, finite=finite,
                     note=f"dropped: {dropped or 'none'}"))
    black = int((e.max(axis=1) <= 0.0).sum()) if len(e) else 0
    out.append(check(AXIS, case, "reference", "kept queries with an all-zero reference", black, 0, finite=finite))
    common = ()
    if mode == "fixed" and base is not None and variant not in ("baseline", "flipped_floor", "flipped_room"):
        bq, be, bs = base
        common, ia, ib = np.intersect1d(qid, bq, return_indices=True)
        if len(common):
            z = np.abs(e[ia] - be[ib]) / np.sqrt(s[ia] ** 2 + bs[ib] ** 2 + 1e-30)
            frac = float((z.max(axis=1) > Z_LIMIT).mean())
            rel = float(np.mean(np.abs(e[ia] - be[ib]) / np.maximum(be[ib], 1e-12)))
            out.append(check(AXIS, case, "reference", f"fraction of kept queries > {Z_LIMIT:g} σ from the baseline",
                             frac, Z_FRACTION_TOL, finite=finite, note=f"{len(common)} compared"))
            out.append(check(AXIS, case, "reference", "mean relative difference to the baseline", rel, MEAN_REL_TOL,
                             finite=finite))
    if mode == "fixed" and variant in ("flipped_floor", "flipped_room"):
        floor_kept = int(np.isin(np.arange(per_face), qid).sum())
        out.append(check(AXIS, case, "reference", "fixed floor queries kept on the flipped face", floor_kept, 0,
                         finite=finite, note="the flipped face must be rejected: its front faces out of the room"))
    if mode == "sampled" and variant in ("flipped_floor", "flipped_room") and len(q):
        on_floor = np.abs(q[:, 2]) < 1e-4
        wrong_side = int((on_floor & (q[:, 5] < 0)).sum())
        out.append(check(AXIS, case, "reference", "kept floor queries whose normal points out of the room",
                         wrong_side, 0, finite=finite))
    return out


AXES = {AXIS: degenerate_geometry}
