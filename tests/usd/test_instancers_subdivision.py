"""read_usd on PointInstancers (against the same scene written as plain references) and on subdivision surfaces
(against the exact limit surface: Catmull–Clark and Loop limit masks, a bicubic B-spline torus)."""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

from gi_bench.errors import UsageError
from gi_bench.scene import Scene
from gi_bench.usd import DEFAULT_SUBDIVISION_LEVEL, UsdReadWarning, read_usd
from gi_bench.usd.subdivision import refine

EXTERNAL = Path(__file__).resolve().parents[2].parent / "shared" / "external"
TEAPOTS = EXTERNAL / "intent_vfx_teapots" / "scenes" / "teapotScene_layout.usd"


# --- stages -----------------------------------------------------------------------------------------


def read_quiet(path, **kwargs) -> tuple[Scene, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = read_usd(path, **kwargs)
    emitted = [str(w.message) for w in caught if issubclass(w.category, UsdReadWarning)]
    assert emitted == scene.metadata["reader_warnings"]
    return scene, emitted


def new_stage(path: Path) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Z")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    return stage


CUBE_QUADS = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]


def cube_points(size: float = 1.0) -> np.ndarray:
    """8 corners of a cube centred on the origin; CUBE_QUADS wind counter-clockwise seen from outside."""
    return (np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float) - 0.5) * size


def define_mesh(stage, path, points, polys, scheme="none") -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(points, np.float32)))
    mesh.CreateFaceVertexCountsAttr([len(p) for p in polys])
    mesh.CreateFaceVertexIndicesAttr([int(i) for p in polys for i in p])
    mesh.CreateSubdivisionSchemeAttr(scheme)
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([(0.5, 0.5, 0.5)])  # no "no material" warning
    return mesh


def material(stage, path, diffuse) -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*diffuse))
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat


def bind(prim, mat) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim if isinstance(prim, Usd.Prim) else prim.GetPrim()).Bind(mat)


def triangle_table(scene: Scene) -> np.ndarray:
    """[T, 12] world triangles (each rotated to start at its smallest corner, winding kept) and their albedo,
    sorted: equal for two scenes with the same surfaces and materials, whatever their mesh split."""
    rows = []
    for mesh in scene.meshes:
        tri = mesh.vertices[mesh.faces].astype(np.float64).round(4)
        keys = tri[:, :, 0] * 1e6 + tri[:, :, 1] * 1e3 + tri[:, :, 2]
        start = np.argmin(keys, axis=1)
        order = (start[:, None] + np.arange(3)) % 3
        tri = np.take_along_axis(tri, order[:, :, None], axis=1)
        albedo = np.broadcast_to(np.asarray(scene.material_of(mesh).albedo), (len(tri), 3))
        rows.append(np.concatenate([tri.reshape(-1, 9), albedo], axis=1))
    table = np.concatenate(rows)
    return table[np.lexsort(table.T[::-1])]


def area_and_volume(scene: Scene) -> tuple[float, float]:
    area = sum(float(m.face_areas().sum()) for m in scene.meshes)
    volume = 0.0
    for m in scene.meshes:
        t = m.vertices[m.faces].astype(np.float64)
        volume += float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum()) / 6.0
    return area, volume


# --- PointInstancer --------------------------------------------------------------------------------

# unit quaternions exact in half precision: 120° about (1, 1, 1), 90° about Z, 180° about X, and identity
QUATS = [(0.5, 0.5, 0.5, 0.5), (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)), (0.0, 1.0, 0.0, 0.0),
         (1.0, 0.0, 0.0, 0.0), (0.5, -0.5, 0.5, 0.5)]
POSITIONS = [(0.0, 0.0, 0.0), (3.0, 1.0, 0.5), (-2.0, 4.0, 1.0), (6.0, -3.0, 2.0), (1.0, -5.0, 0.0)]
SCALES = [(1.0, 1.0, 1.0), (2.0, 2.0, 2.0), (0.5, 1.5, 1.0), (1.0, 1.0, 1.0), (-1.0, 1.0, 1.0)]  # last: a mirror
PROTO_INDICES = [0, 1, 0, 1, 1]
INVISIBLE = [3]


def _prototypes(stage, root: str) -> tuple[str, str]:
    """Two prototypes under `root`: a cube Mesh (red, bound inside it) and an Xform lamp whose Mesh sits under a
    translated, rotated child Xform (blue, bound inside it). The lamp root has its own translate."""
    box = define_mesh(stage, f"{root}/box", cube_points(), CUBE_QUADS)
    bind(box, material(stage, f"{root}/box/Looks/red", (0.8, 0.1, 0.1)))
    lamp = UsdGeom.Xform.Define(stage, f"{root}/lamp")
    lamp.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 1.0))
    arm = UsdGeom.Xform.Define(stage, f"{root}/lamp/arm")
    arm.AddTranslateOp().Set(Gf.Vec3d(0.25, 0.0, 0.5))
    arm.AddRotateZOp().Set(30.0)
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 0.5, 0], [0, 0.5, 0], [0.5, 0.25, 0.7]], float)
    shade = define_mesh(stage, f"{root}/lamp/arm/shade", pts, [[0, 3, 2, 1], [0, 1, 4], [1, 2, 4], [2, 3, 4],
                                                                [3, 0, 4]])
    bind(shade, material(stage, f"{root}/lamp/Looks/blue", (0.1, 0.2, 0.9)))
    return f"{root}/box", f"{root}/lamp"


def _instancer_parent(stage) -> UsdGeom.Xform:
    parent = UsdGeom.Xform.Define(stage, "/World/set")
    parent.AddTranslateOp().Set(Gf.Vec3d(10.0, -2.0, 0.0))
    parent.AddRotateZOp().Set(20.0)
    parent.AddScaleOp().Set(Gf.Vec3f(1.5, 1.5, 1.5))
    return parent


def write_instancer_scene(path: Path) -> None:
    stage = new_stage(path)
    _instancer_parent(stage)
    inst = UsdGeom.PointInstancer.Define(stage, "/World/set/scatter")
    box, lamp = _prototypes(stage, "/World/set/scatter/Prototypes")
    rel = inst.CreatePrototypesRel()
    rel.AddTarget(box)
    rel.AddTarget(lamp)
    inst.CreateProtoIndicesAttr(PROTO_INDICES)
    inst.CreatePositionsAttr([Gf.Vec3f(*p) for p in POSITIONS])
    inst.CreateOrientationsAttr([Gf.Quath(*q) for q in QUATS])
    inst.CreateScalesAttr([Gf.Vec3f(*s) for s in SCALES])
    inst.CreateIdsAttr(list(range(len(POSITIONS))))
    inst.CreateInvisibleIdsAttr(INVISIBLE)
    stage.Save()


def write_reference_scene(path: Path) -> None:
    """The same scene with one referenced copy of a class prototype per shown instance."""
    stage = new_stage(path)
    _instancer_parent(stage)
    UsdGeom.Xform.Define(stage, "/World/set/scatter")
    stage.CreateClassPrim("/_prototypes")
    box, lamp = _prototypes(stage, "/_prototypes")
    for i, (pos, q, s, p) in enumerate(zip(POSITIONS, QUATS, SCALES, PROTO_INDICES, strict=True)):
        if i in INVISIBLE:
            continue
        copy = UsdGeom.Xform.Define(stage, f"/World/set/scatter/copy{i}")
        copy.AddTranslateOp().Set(Gf.Vec3d(*pos))
        copy.AddOrientOp().Set(Gf.Quatf(*q))
        copy.AddScaleOp().Set(Gf.Vec3f(*s))
        child = stage.DefinePrim(f"/World/set/scatter/copy{i}/proto")
        child.GetReferences().AddInternalReference(box if p == 0 else lamp)
    stage.Save()


def test_point_instancer_reads_as_its_referenced_copies(tmp_path):
    write_instancer_scene(tmp_path / "instancer.usda")
    write_reference_scene(tmp_path / "copies.usda")
    got, got_warnings = read_quiet(tmp_path / "instancer.usda")
    want, _ = read_quiet(tmp_path / "copies.usda")
    assert got_warnings == []
    # 4 shown instances (id 3 is invisible): 2 boxes of 12 triangles, 2 lamps of 6; no prototype read stand-alone
    assert got.num_triangles == want.num_triangles == 2 * 12 + 2 * 6
    assert len(got.meshes) == len(want.meshes) == 4
    np.testing.assert_allclose(triangle_table(got), triangle_table(want), atol=2e-4)
    assert {n: (m.albedo, m.emission) for n, m in got.materials.items()} == \
           {n: (m.albedo, m.emission) for n, m in want.materials.items()}
    assert len({m.name for m in got.meshes}) == len(got.meshes)  # names stay unique
    for mesh in got.meshes:  # the scene.py rule: vertex normals agree with the winding, mirror included
        dots = np.einsum("fkc,fc->fk", mesh.normals[mesh.faces], mesh.face_normals())
        assert np.all(dots > 0), mesh.name
    sources = set(got.metadata["mesh_prims"].values())
    assert sources == {"/World/set/scatter/Prototypes/box", "/World/set/scatter/Prototypes/lamp/arm/shade"}


def test_nested_point_instancers_and_prototypes_outside_the_instancer(tmp_path):
    path = tmp_path / "nested.usda"
    stage = new_stage(path)
    # prototypes elsewhere in the scene: not read stand-alone
    define_mesh(stage, "/World/library/crate", cube_points(0.5), CUBE_QUADS)
    cluster = UsdGeom.Xform.Define(stage, "/World/library/cluster")
    cluster.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 1.0))
    inner = UsdGeom.PointInstancer.Define(stage, "/World/library/cluster/row")
    inner.AddTranslateOp().Set(Gf.Vec3d(0.0, 100.0, 0.0))
    inner.CreatePrototypesRel().AddTarget("/World/library/crate")
    inner.CreateProtoIndicesAttr([0, 0, 0])
    inner.CreatePositionsAttr([(0, 0, 0), (0, 2, 0), (0, 4, 0)])
    UsdLux.SphereLight.Define(stage, "/World/library/cluster/bulb")
    outer = UsdGeom.PointInstancer.Define(stage, "/World/field")
    outer.CreatePrototypesRel().AddTarget("/World/library/cluster")
    outer.CreateProtoIndicesAttr([0, 0])
    outer.CreatePositionsAttr([(0, 0, 0), (10, 0, 0)])
    stage.Save()
    scene, emitted = read_quiet(path)
    centres = sorted(tuple(np.round(m.vertices.mean(axis=0), 6)) for m in scene.meshes)
    want = sorted((x, 100.0 + y, 1.0) for x in (0.0, 10.0) for y in (0.0, 2.0, 4.0))
    assert centres == want  # no crate at the library's own place, no cluster at its own
    assert scene.lights == []
    assert [w for w in emitted if "light" in w] == [
        "/World/field: prototype /World/library/cluster holds 1 light(s) (/World/library/cluster/bulb); lights in "
        "PointInstancer prototypes are not read"]


def test_point_instancer_problems_warn_naming_it(tmp_path):
    path = tmp_path / "broken.usda"
    stage = new_stage(path)
    define_mesh(stage, "/World/proto", cube_points(), CUBE_QUADS)
    short = UsdGeom.PointInstancer.Define(stage, "/World/short")
    short.CreatePrototypesRel().AddTarget("/World/proto")
    short.CreateProtoIndicesAttr([0, 0, 0])
    short.CreatePositionsAttr([(0, 0, 0)])
    odd = UsdGeom.PointInstancer.Define(stage, "/World/odd")
    odd.CreatePrototypesRel().AddTarget("/World/proto")
    odd.CreatePrototypesRel().AddTarget("/World/missing")
    odd.CreateProtoIndicesAttr([0, 1, 5])
    odd.CreatePositionsAttr([(0, 0, 0), (2, 0, 0), (4, 0, 0)])
    odd.CreateScalesAttr([(1, 1, 1)])
    stage.Save()
    scene, emitted = read_quiet(path)
    assert scene.num_triangles == 12  # odd's instance 0 only
    for prim, what in (("/World/short", "1 positions for 3 protoIndices"),
                       ("/World/odd", "prototype /World/missing does not exist"),
                       ("/World/odd", "1 protoIndices outside the 2 prototypes"),
                       ("/World/odd", "1 scales for 3 instances")):
        assert sum(w.startswith(f"{prim}: ") and what in w for w in emitted) == 1, (prim, what, emitted)


def _independent_teapot_count(stage: Usd.Stage) -> tuple[int, int, list[np.ndarray]]:
    """(native teapot instances outside PointInstancers, shown PointInstancer instances, instance positions)."""
    native, shown, positions = 0, 0, []
    it = iter(Usd.PrimRange.Stage(stage))
    for prim in it:
        if prim.IsA(UsdGeom.PointInstancer):
            pi = UsdGeom.PointInstancer(prim)
            mask = np.asarray(pi.ComputeMaskAtTime(Usd.TimeCode.Default()), bool)
            n = len(pi.GetProtoIndicesAttr().Get())
            shown += int(mask.sum()) if len(mask) else n
            world = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(prim))
            pts = np.asarray(pi.GetPositionsAttr().Get(), float)
            positions.append(pts @ world[:3, :3] + world[3, :3])
            it.PruneChildren()
        elif prim.IsInstance():
            native += 1
    return native, shown, positions


def _cage_triangles(asset: Path) -> int:
    stage = Usd.Stage.Open(str(asset))
    return sum(int((np.asarray(UsdGeom.Mesh(p).GetFaceVertexCountsAttr().Get()) - 2).sum())
               for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))


def test_teapot_layout_reads_its_point_instanced_teapots():
    if not TEAPOTS.is_file():
        pytest.skip(f"external test data not found at {TEAPOTS}")
    stage = Usd.Stage.Open(str(TEAPOTS))
    native, shown, positions = _independent_teapot_count(stage)
    per_teapot = _cage_triangles(TEAPOTS.parents[1] / "assets" / "teapot" / "geo" / "UtahTeapot.usd")
    assert shown > 0 and native > 0
    start = time.perf_counter()
    scene, emitted = read_quiet(TEAPOTS, subdivision_level=0)
    seconds = time.perf_counter() - start
    assert scene.num_triangles == (native + shown) * per_teapot  # before: native * per_teapot
    assert not [w for w in emitted if "PointInstancer" in w]
    assert seconds < 60, seconds
    # every instanced teapot stands at its instance's position (Y up -> Z up: (x, y, z) -> (x, -z, y))
    centres = np.array([m.vertices.mean(axis=0) for m in scene.meshes])
    for pts in positions:
        z_up = np.stack([pts[:, 0], -pts[:, 2], pts[:, 1]], axis=1)
        nearest = np.linalg.norm(centres[None, :, :2] - z_up[:, None, :2], axis=2).min(axis=1)
        assert nearest.max() < 0.2


# --- subdivision: the reader ---------------------------------------------------------------------


def _subdiv_cube(path: Path, edit=None) -> None:
    """A Catmull-Clark cube cage at /World/cage; ``edit(mesh)`` may author more before saving."""
    stage = new_stage(path)
    mesh = define_mesh(stage, "/World/cage", cube_points(), CUBE_QUADS, scheme="catmullClark")
    if edit is not None:
        edit(mesh)
    stage.Save()


def test_cube_cage_refines_to_a_limit_surface(tmp_path):
    path = tmp_path / "cube.usda"
    _subdiv_cube(path)
    areas, volumes = [], []
    for level in range(6):
        scene, emitted = read_quiet(path, subdivision_level=level)
        assert emitted == []
        assert scene.num_triangles == 12 * 4**level  # a cube cage is 12 triangles; each level x4
        area, volume = area_and_volume(scene)
        areas.append(area)
        volumes.append(volume)
        for mesh in scene.meshes:  # smooth normals, outward, agreeing with the winding
            assert np.all(np.einsum("vc,vc->v", mesh.normals, mesh.vertices) > 0)
    assert (areas[0], volumes[0]) == pytest.approx((6.0, 1.0))
    # monotone, geometric convergence (Catmull-Clark's error falls by ~4 per level)
    da, dv = np.diff(areas), np.diff(volumes)
    assert np.all(da < 0) and np.all(dv < 0)
    assert np.all((da[2:] / da[1:-1] > 0.2) & (da[2:] / da[1:-1] < 0.3)), da
    assert np.all((dv[2:] / dv[1:-1] > 0.2) & (dv[2:] / dv[1:-1] < 0.3)), dv
    # Richardson extrapolation for an O(4^-k) error: levels (3, 4) and (4, 5) agree on the limit's area
    limit_34 = areas[4] + (areas[4] - areas[3]) / 3.0
    limit_45 = areas[5] + (areas[5] - areas[4]) / 3.0
    assert abs(limit_45 - limit_34) < 2e-4 * limit_45
    errors = np.abs(np.array(areas) - limit_45)
    assert np.all(np.diff(errors) < 0)
    # the default level is what read_usd does without being told
    default, _ = read_quiet(path)
    assert default.num_triangles == 12 * 4**DEFAULT_SUBDIVISION_LEVEL


def _cc_limit(points: np.ndarray, quads: np.ndarray, v: int) -> np.ndarray:
    """Catmull-Clark limit position of interior vertex v of an all-quad mesh:
    (n^2 v + 4 sum(edge neighbours) + sum(diagonal neighbours)) / (n (n + 5))."""
    rows, pos = np.nonzero(quads == v)
    edge = {int(quads[r, (i + 1) % 4]) for r, i in zip(rows, pos, strict=True)}
    edge |= {int(quads[r, (i + 3) % 4]) for r, i in zip(rows, pos, strict=True)}
    diag = [int(quads[r, (i + 2) % 4]) for r, i in zip(rows, pos, strict=True)]
    n = len(rows)
    assert len(edge) == n
    return (n * n * points[v] + 4 * points[sorted(edge)].sum(axis=0) + points[diag].sum(axis=0)) / (n * (n + 5))


def test_catmull_clark_vertices_converge_to_the_limit_mask():
    pts = cube_points()
    quads = np.array(CUBE_QUADS)
    counts, fvi = np.full(6, 4), quads.reshape(-1)
    exact = np.array([_cc_limit(pts, quads, v) for v in range(8)])  # valence-3 corners
    np.testing.assert_allclose(np.abs(exact), 0.25)  # (9 v + 4 sum e + sum f) / 24 on the cube
    distance = []
    for level in range(1, 6):
        r = refine(counts, fvi, 8, "catmullClark", level)
        p = r.points(pts)
        q = r.fvi.reshape(-1, 4)
        # the limit point does not change under refinement: the mask on level k gives the same point
        np.testing.assert_allclose([_cc_limit(p, q, v) for v in range(8)], exact, atol=1e-12)
        # nor for the vertices born at level 1 (an edge point, valence 4; a face point, valence 4)
        if level == 1:
            born = {v: _cc_limit(p, q, v) for v in (8, 8 + 12)}
        else:
            for v, want in born.items():
                np.testing.assert_allclose(_cc_limit(p, q, v), want, atol=1e-12)
        distance.append(np.linalg.norm(p[:8] - exact, axis=1).max())
    assert np.all(np.diff(distance) < 0) and distance[-1] < 1e-3


def _bspline(t: np.ndarray) -> np.ndarray:
    """Centred uniform cubic B-spline basis: 2/3 - t^2 + |t|^3 / 2 on |t| <= 1, (2 - |t|)^3 / 6 on 1..2."""
    a = np.abs(t)
    return np.where(a <= 1, 2.0 / 3.0 - a**2 + a**3 / 2.0, np.where(a < 2, (2.0 - a) ** 3 / 6.0, 0.0))


def _torus(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    u, v = 2 * np.pi * i / n, 2 * np.pi * j / m
    r = 1.0 + 0.35 * np.cos(v) + 0.1 * np.sin(3 * u)  # not a surface of revolution
    pts = np.stack([r * np.cos(u), r * np.sin(u), 0.35 * np.sin(v)], axis=-1).reshape(-1, 3)
    idx = lambda a, b: (a % n) * m + (b % m)  # noqa: E731
    quads = np.array([[idx(a, b), idx(a + 1, b), idx(a + 1, b + 1), idx(a, b + 1)]
                      for a in range(n) for b in range(m)])
    return pts, quads


def test_regular_catmull_clark_is_the_bicubic_bspline_surface():
    """On an all-valence-4 torus Catmull–Clark is the uniform bicubic B-spline of the cage: the limit masks
    of every refined vertex lie on it at the vertex's parameters."""
    n, m = 8, 6
    pts, quads = _torus(n, m)
    # each cage corner's (u, v) in its face, unwrapped; carried to refined corners by the face-varying map
    a, b = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = a.reshape(-1), b.reshape(-1)
    corner_uv = np.stack([np.stack([a, a + 1, a + 1, a], 1), np.stack([b, b, b + 1, b + 1], 1)], -1).reshape(-1, 2)
    for level in (1, 2, 3):
        r = refine(np.full(len(quads), 4), quads.reshape(-1), len(pts), "catmullClark", level)
        p = r.points(pts)
        uv = r.primvar(corner_uv.astype(float), "faceVarying")
        vertex_uv = np.zeros((r.num_points, 2))
        vertex_uv[r.fvi] = uv
        q = r.fvi.reshape(-1, 4)
        sample = np.random.default_rng(level).choice(r.num_points, 40, replace=False)
        for v in sample:
            wu = _bspline(vertex_uv[v, 0] - np.arange(-2, n + 3)[:, None])  # [K, 1], periodic by wrapping
            wv = _bspline(vertex_uv[v, 1] - np.arange(-2, m + 3)[None, :])
            weights = wu * wv
            ia, ib = np.meshgrid(np.arange(-2, n + 3) % n, np.arange(-2, m + 3) % m, indexing="ij")
            want = np.einsum("ab,abc->c", weights, pts[(ia * m + ib)])
            np.testing.assert_allclose(_cc_limit(p, q, int(v)), want, atol=1e-12)


def _octahedron() -> tuple[np.ndarray, np.ndarray]:
    pts = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    tris = []
    for x in (0, 1):
        for y in (2, 3):
            for z in (4, 5):
                t = [x, y, z]
                if np.dot(np.cross(pts[y] - pts[x], pts[z] - pts[x]), pts[t].mean(axis=0)) < 0:
                    t = [x, z, y]
                tris.append(t)
    return pts, np.array(tris)


def _loop_limit(points: np.ndarray, tris: np.ndarray, v: int) -> np.ndarray:
    """Loop limit position: (1 - n w) v + w sum(neighbours), w = 1 / (3 / (8 beta) + n)."""
    ring = sorted(set(tris[np.any(tris == v, axis=1)].reshape(-1).tolist()) - {v})
    n = len(ring)
    beta = (0.625 - (0.375 + 0.25 * math.cos(2 * math.pi / n)) ** 2) / n
    w = 1.0 / (3.0 / (8.0 * beta) + n)
    return (1 - n * w) * points[v] + w * points[ring].sum(axis=0)


def test_loop_octahedron_converges_to_its_limit(tmp_path):
    pts, tris = _octahedron()
    exact = np.array([_loop_limit(pts, tris, v) for v in range(6)])
    for level in range(1, 5):
        r = refine(np.full(8, 3), tris.reshape(-1), 6, "loop", level)
        p, t = r.points(pts), r.fvi.reshape(-1, 3)
        assert len(t) == 8 * 4**level
        np.testing.assert_allclose([_loop_limit(p, t, v) for v in range(6)], exact, atol=1e-12)
        if level == 1:
            born = _loop_limit(p, t, 6)  # an edge vertex, valence 6
        else:
            np.testing.assert_allclose(_loop_limit(p, t, 6), born, atol=1e-12)
    path = tmp_path / "octa.usda"
    stage = new_stage(path)
    define_mesh(stage, "/World/octa", pts, tris.tolist(), scheme="loop")
    stage.Save()
    areas = []
    for level in range(5):
        scene, emitted = read_quiet(path, subdivision_level=level)
        assert emitted == [] and scene.num_triangles == 8 * 4**level
        areas.append(area_and_volume(scene)[0])
    d = np.diff(areas)
    assert np.all(d < 0) and np.all((d[2:] / d[1:-1] > 0.2) & (d[2:] / d[1:-1] < 0.3)), d


def test_creases_and_corners(tmp_path):
    edges = sorted({tuple(sorted((q[i], q[(i + 1) % 4]))) for q in CUBE_QUADS for i in range(4)})
    indices = [int(v) for e in edges for v in e]

    def read(name, sharpness, level=3, corners=None):
        path = tmp_path / f"{name}.usda"

        def edit(mesh):
            if sharpness is not None:
                mesh.CreateCreaseIndicesAttr(indices)
                mesh.CreateCreaseLengthsAttr([2] * len(edges))
                mesh.CreateCreaseSharpnessesAttr([float(sharpness)] * len(edges))
            if corners is not None:
                mesh.CreateCornerIndicesAttr(list(range(8)))
                mesh.CreateCornerSharpnessesAttr([float(corners)] * 8)

        _subdiv_cube(path, edit)
        scene, emitted = read_quiet(path, subdivision_level=level)
        assert emitted == []
        return scene

    # infinitely sharp creases on every edge keep the cube exactly
    assert area_and_volume(read("sharp", 10)) == pytest.approx((6.0, 1.0), abs=1e-6)
    # semi-sharp creases: the sharper, the closer to the cube
    volumes = [area_and_volume(read(f"s{s}", s))[1] for s in (None, 0.5, 1, 2, 2.5)]
    assert np.all(np.diff(volumes) > 0) and volumes[-1] < 1.0, volumes
    # sharpness drops by one per level: 3 levels of a sharpness-3 crease are all sharp, the cube again
    assert area_and_volume(read("s3", 3))[1] == pytest.approx(1.0, abs=1e-9)
    # sharp corners stay put while the faces round off
    scene = read("corners", None, level=2, corners=10)
    verts = np.concatenate([m.vertices for m in scene.meshes]).astype(float)
    for corner in cube_points():
        assert np.linalg.norm(verts - corner, axis=1).min() < 1e-6
    assert area_and_volume(scene)[1] < 0.95


def test_open_surfaces_follow_interpolate_boundary(tmp_path):
    """A flat 3x3 grid stays flat; edgeAndCorner (the default) keeps its 4 corners, edgeOnly rounds them."""
    g = np.array([[x, y, 0.0] for y in range(4) for x in range(4)])
    quads = [[y * 4 + x, y * 4 + x + 1, (y + 1) * 4 + x + 1, (y + 1) * 4 + x] for y in range(3) for x in range(3)]
    out = {}
    for rule in ("edgeAndCorner", "edgeOnly"):
        path = tmp_path / f"{rule}.usda"
        stage = new_stage(path)
        define_mesh(stage, "/World/grid", g, quads, scheme="catmullClark").CreateInterpolateBoundaryAttr(rule)
        stage.Save()
        scene, emitted = read_quiet(path, subdivision_level=3)
        assert emitted == []
        verts = np.concatenate([m.vertices for m in scene.meshes]).astype(float)
        assert np.abs(verts[:, 2]).max() < 1e-9
        out[rule] = min(np.linalg.norm(verts - (0.0, 0.0, 0.0), axis=1))
    assert out["edgeAndCorner"] < 1e-9 and out["edgeOnly"] > 0.1


def test_geom_subsets_and_primvars_follow_refinement(tmp_path):
    path = tmp_path / "subsets.usda"
    stage = new_stage(path)
    mesh = define_mesh(stage, "/World/cage", cube_points(), CUBE_QUADS, scheme="catmullClark")
    mesh.CreateNormalsAttr([(0.0, 0.0, 1.0)] * 8)  # ignored on a subdivision surface (the USD spec)
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    red, blue = material(stage, "/World/Looks/red", (0.9, 0.1, 0.1)), material(stage, "/World/Looks/blue",
                                                                                (0.1, 0.1, 0.9))
    api = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    top = api.CreateMaterialBindSubset("top", Vt.IntArray([1]))  # face 1 faces +z
    rest = api.CreateMaterialBindSubset("rest", Vt.IntArray([0, 2, 3, 4, 5]))
    bind(top, red)
    bind(rest, blue)
    plain = define_mesh(stage, "/World/painted", cube_points() + (3.0, 0.0, 0.0), CUBE_QUADS, scheme="catmullClark")
    colours = np.eye(3)[[0, 1, 2, 0, 1, 2]] * 0.5 + 0.25  # one colour per cage face
    UsdGeom.PrimvarsAPI(plain).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                             UsdGeom.Tokens.uniform).Set(Vt.Vec3fArray.FromNumpy(
                                                 colours.astype(np.float32)))
    stage.Save()
    scene, emitted = read_quiet(path, subdivision_level=2)
    assert emitted == []
    by_name = {m.name: m for m in scene.meshes}
    assert set(by_name) == {"cage_top", "cage_rest", "painted"}
    assert by_name["cage_top"].num_faces == 1 * 16 * 2 and by_name["cage_rest"].num_faces == 5 * 16 * 2
    assert scene.materials[by_name["cage_top"].material].albedo == pytest.approx((0.9, 0.1, 0.1))
    top_mesh = by_name["cage_top"]
    assert np.all(top_mesh.vertices[top_mesh.faces].mean(axis=1)[:, 2] > 0.2)  # the children of the top face
    assert np.all(np.einsum("vc,vc->v", top_mesh.normals, top_mesh.vertices) > 0)  # not the authored +z normals
    painted = by_name["painted"]
    centroid = painted.vertices[painted.faces].mean(axis=1) - (3.0, 0.0, 0.0)
    # each refined triangle carries the colour of the cage face it came from (found by its direction)
    face_dirs = np.array([[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0]], float)
    source = np.argmax(centroid @ face_dirs.T, axis=1)
    np.testing.assert_allclose(painted.face_albedo, colours[source], atol=1e-6)


def test_unsupported_subdivision_features_warn_once_naming_the_prim(tmp_path):
    path = tmp_path / "odd.usda"
    stage = new_stage(path)
    pts = cube_points()
    open_box = define_mesh(stage, "/World/none_boundary", pts, CUBE_QUADS[:5], scheme="catmullClark")
    open_box.CreateInterpolateBoundaryAttr("none")
    define_mesh(stage, "/World/smooth_tris", pts + 2, [[0, 2, 3], [0, 3, 1]] + CUBE_QUADS[1:],
                scheme="catmullClark").CreateTriangleSubdivisionRuleAttr("smooth")
    define_mesh(stage, "/World/loop_quads", pts + 4, CUBE_QUADS, scheme="loop")
    bad = define_mesh(stage, "/World/bad_creases", pts + 6, CUBE_QUADS, scheme="catmullClark")
    bad.CreateCreaseIndicesAttr([0, 1, 2])
    bad.CreateCreaseLengthsAttr([2])
    bad.CreateCreaseSharpnessesAttr([1.0])
    define_mesh(stage, "/World/unknown", pts + 8, CUBE_QUADS, scheme="catmullClark").GetSubdivisionSchemeAttr().Set(
        "butterfly")
    uv = define_mesh(stage, "/World/indexed_uv", pts + 10, CUBE_QUADS, scheme="catmullClark")
    colour = UsdGeom.PrimvarsAPI(uv).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                                   UsdGeom.Tokens.faceVarying)
    colour.Set([(0.2, 0.4, 0.6), (0.6, 0.4, 0.2)])
    colour.SetIndices(Vt.IntArray([0, 1, 1, 0] * 6))
    stage.Save()
    scene, emitted = read_quiet(path, subdivision_level=1)
    expected = {"/World/none_boundary": "interpolateBoundary 'none'",
                "/World/smooth_tris": "triangleSubdivisionRule 'smooth'",
                "/World/loop_quads": "not triangles",
                "/World/bad_creases": "creases malformed",
                "/World/unknown": "subdivisionScheme 'butterfly'",
                "/World/indexed_uv": "indexed faceVarying primvar 'displayColor'"}
    for prim, what in expected.items():
        hits = [w for w in emitted if w.startswith(f"{prim}: ")]
        assert len(hits) == 1 and what in hits[0], (prim, emitted)
    assert len(emitted) == len(expected), emitted
    counts = {scene.metadata["mesh_prims"][m.name]: m.num_faces for m in scene.meshes}
    assert counts["/World/unknown"] == 12  # read as its cage
    assert counts["/World/loop_quads"] == 12 * 4  # triangulated, then one Loop level
    assert counts["/World/none_boundary"] == 5 * 4 * 2


def test_subdivision_level_is_checked(tmp_path):
    path = tmp_path / "cube.usda"
    _subdiv_cube(path)
    for bad in (-1, 7, 1.5, True, "2"):
        with pytest.raises(UsageError, match="subdivision level"):
            read_usd(path, subdivision_level=bad)


def test_subdivision_level_option_of_render_and_inspect(tmp_path, capsys):
    import re

    from gi_bench.cli import build_parser, main
    from gi_bench.cli import render as render_cli
    from gi_bench.cli.args import SUBDIVISION_LEVEL_HELP
    from gi_bench.pipeline.render_usd import RenderConfig
    from gi_bench.usd import MAX_SUBDIVISION_LEVEL

    # the help text, written out so --help imports no library, names the library's values
    assert re.search(r"default: (\d+)", SUBDIVISION_LEVEL_HELP).group(1) == str(DEFAULT_SUBDIVISION_LEVEL)
    assert re.search(r"at most (\d+)", SUBDIVISION_LEVEL_HELP).group(1) == str(MAX_SUBDIVISION_LEVEL)
    parser = build_parser()
    config = render_cli.from_args(parser.parse_args(["render", "scene.usda", "--out", "x"]))
    assert config.subdivision_level == DEFAULT_SUBDIVISION_LEVEL
    assert config.settings()["subdivision_level"] == DEFAULT_SUBDIVISION_LEVEL
    config = render_cli.from_args(parser.parse_args(["render", "scene.usda", "--out", "x", "--subdivision-level", "0"]))
    assert config.subdivision_level == 0 and config.validate() == []
    problems = RenderConfig(scene="s.usda", out="x", subdivision_level=9).validate()
    assert any("--subdivision-level" in p for p in problems)
    path = tmp_path / "cube.usda"
    _subdiv_cube(path)
    for argv, triangles in ((["inspect", str(path)], 12 * 4**DEFAULT_SUBDIVISION_LEVEL),
                            (["inspect", str(path), "--subdivision-level", "1"], 48)):
        assert main(argv) == 0
        assert f"triangles  {triangles}\n" in capsys.readouterr().out


def test_prototype_visibility(tmp_path):
    """An invisible prototype root hides its instances; an invisible scope above a prototype does not (it only
    keeps the prototype from being drawn in place, which prototypes never are)."""
    path = tmp_path / "hidden.usda"
    stage = new_stage(path)
    UsdGeom.Scope.Define(stage, "/World/library").CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    define_mesh(stage, "/World/library/shown", cube_points(), CUBE_QUADS)
    define_mesh(stage, "/World/library/hidden", cube_points(), CUBE_QUADS).CreateVisibilityAttr(
        UsdGeom.Tokens.invisible)
    inst = UsdGeom.PointInstancer.Define(stage, "/World/scatter")
    inst.CreatePrototypesRel().SetTargets(["/World/library/shown", "/World/library/hidden"])
    inst.CreateProtoIndicesAttr([0, 1, 0])
    inst.CreatePositionsAttr([(0, 0, 0), (5, 0, 0), (10, 0, 0)])
    stage.Save()
    scene, emitted = read_quiet(path)
    assert sorted(float(m.vertices[:, 0].mean()) for m in scene.meshes) == [0.0, 10.0]
    assert any(w.startswith("/World/library/hidden: ") and "invisible" in w for w in emitted), emitted


@pytest.mark.parametrize("mirror", [False, True])
def test_left_handed_and_mirrored_subdivision_surfaces_face_outward(tmp_path, mirror):
    path = tmp_path / "left.usda"
    stage = new_stage(path)
    mesh = define_mesh(stage, "/World/cage", cube_points(), [q[::-1] for q in CUBE_QUADS], scheme="catmullClark")
    mesh.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    if mirror:
        mesh.AddScaleOp().Set(Gf.Vec3f(-1.0, 1.0, 2.0))
    stage.Save()
    scene, emitted = read_quiet(path, subdivision_level=2)
    assert emitted == []
    (got,) = scene.meshes
    centroid = got.vertices[got.faces].mean(axis=1)
    assert np.all(np.einsum("fc,fc->f", got.face_normals(), centroid) > 0)  # the winding faces outward
    assert np.all(np.einsum("vc,vc->v", got.normals, got.vertices) > 0)  # so do the smooth normals
