"""Tests of gi_bench.render.mitsuba_scene: grouping, per-face albedo, UsdLux lights, bad input."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from helpers.analytic import corner_form_factor

from gi_bench.errors import UsageError
from gi_bench.generators import generate_scene
from gi_bench.generators.geometry import TriSoup, add_cylinder
from gi_bench.render.backend import load_mitsuba
from gi_bench.render.mitsuba_scene import ConversionWarning, to_mitsuba
from gi_bench.scene import Light, Material, Mesh, Scene

mi, dr, _INFO = load_mitsuba()

ALBEDO_LEFT = (0.2, 0.4, 0.6)
ALBEDO_RIGHT = (0.7, 0.5, 0.3)


def _pose(x: float, y: float, z: float, rot: np.ndarray | None = None) -> np.ndarray:
    m = np.eye(4)
    if rot is not None:
        m[:3, :3] = rot
    m[:3, 3] = (x, y, z)
    return m


def _grid_floor(name: str, material: str, half: float = 1.0, n: int = 8, z: float = 0.0,
                split_albedo: bool = False) -> Mesh:
    """A square [-half, half]² at height z, facing +Z, tessellated into 2·n² triangles."""
    xs = np.linspace(-half, half, n + 1)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    verts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    a, b, c, d = i, i + n + 1, i + n + 2, i + 1  # (x, y), (x+1, y), (x+1, y+1), (x, y+1)
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    normals = np.tile([0.0, 0.0, 1.0], (verts.shape[0], 1))
    face_albedo = None
    if split_albedo:
        cx = verts[faces].mean(axis=1)[:, 0]
        face_albedo = np.where(cx[:, None] < 0, ALBEDO_LEFT, ALBEDO_RIGHT)
    return Mesh(name, verts, faces, normals, material, face_albedo=face_albedo, category="floor")


def _rect_down(z: float = 2.0, **kw) -> Light:
    """A rect light at height z; identity rotation, so it emits along −Z (down)."""
    return Light(kw.pop("name", "panel"), "rect", transform=_pose(0.0, 0.0, z), **kw)


def _floor_scene(lights: list[Light], split_albedo: bool = False) -> Scene:
    return Scene(meshes=[_grid_floor("floor", "floor_mat", split_albedo=split_albedo)],
                 materials={"floor_mat": Material("floor_mat", albedo=(0.5, 0.5, 0.5))}, lights=lights)


def _cast(ms, origin, direction):
    """Ray-cast one ray; returns the surface interaction."""
    ray = mi.Ray3f(mi.Point3f(*[float(v) for v in origin]), mi.Vector3f(*[float(v) for v in direction]))
    return ray, ms.mi_scene.ray_intersect(ray)


def _emitted(ms, si) -> np.ndarray:
    return np.asarray(si.emitter(ms.mi_scene).eval(si).numpy()).reshape(-1)[:3]


# --- grouping ----------------------------------------------------------------------------------


def test_tiny_scene_groups_into_few_instances():
    scene = generate_scene("tiny", 0, 0)
    ms = to_mitsuba(scene)
    st = ms.stats
    emissive_keys = {tuple(scene.materials[m.material].emission) for m in scene.meshes
                     if scene.materials[m.material].is_emissive}
    assert st["groups"]["diffuse"] == 1 and st["groups"]["glossy"] == 0
    assert st["groups"]["emissive"] == len(emissive_keys)
    assert st["bsdfs"] <= 2  # face-colour diffuse + black light BSDF
    assert st["triangles_in"] == scene.num_triangles
    assert st["triangles"] == st["triangles_in"] - st["triangles_dropped"]
    mitsuba_tris = sum(int(g.shape.face_count()) for g in ms.groups if g.kind != "light")
    assert mitsuba_tris == st["triangles"]
    lights = [lt for lt in scene.emissive_lights()]
    assert st["emitters"] == len(lights) + len(emissive_keys) == len(ms.mi_scene.emitters())
    assert st["backend"]["variant"] == _INFO.variant
    assert isinstance(st["warnings"], list)
    # every merged triangle maps back to a real face with the same albedo
    diffuse = next(g for g in ms.groups if g.kind == "diffuse")
    k = np.linspace(0, diffuse.num_faces - 1, 50).astype(int)
    for mesh_i, face_i in zip(diffuse.source_mesh[k], diffuse.source_face[k], strict=True):
        mesh = scene.meshes[mesh_i]
        assert not scene.materials[mesh.material].is_emissive
        assert face_i < mesh.num_faces


def test_glossy_meshes_share_one_principled_bsdf_with_face_attributes():
    floor_a = _grid_floor("a", "shiny_a", n=2, z=0.0)
    floor_b = _grid_floor("b", "shiny_b", n=2, z=0.0)
    floor_b.vertices[:, 0] += 5.0
    scene = Scene(meshes=[floor_a, floor_b],
                  materials={"shiny_a": Material("shiny_a", (0.1, 0.2, 0.3), roughness=0.3, metallic=0.5),
                             "shiny_b": Material("shiny_b", (0.7, 0.8, 0.9), roughness=0.3, metallic=0.5)},
                  lights=[_rect_down()])
    ms = to_mitsuba(scene)
    assert ms.stats["groups"]["glossy"] == 1 and ms.stats["groups"]["diffuse"] == 0
    glossy = next(g for g in ms.groups if g.kind == "glossy").shape
    assert glossy.bsdf().class_name() == "Principled"
    ctx = mi.BSDFContext()
    wo = mi.Vector3f(0.3, 0.0, math.sqrt(1 - 0.09))
    for x, material in ((0.3, "shiny_a"), (5.3, "shiny_b")):
        ray, si = _cast(ms, (x, 0.2, 1.0), (0, 0, -1))
        got = si.bsdf(ray).eval(ctx, si, wo).numpy().reshape(-1)
        m = scene.materials[material]
        ref = mi.load_dict({"type": "principled", "base_color": {"type": "rgb", "value": list(m.albedo)},
                            "roughness": m.roughness, "metallic": m.metallic})
        want = ref.eval(ctx, si, wo).numpy().reshape(-1)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)


def test_hits_map_back_to_groups_and_source_faces():
    scene = _floor_scene([_rect_down()])
    ms = to_mitsuba(scene)
    origins = mi.Point3f(mi.Float([0.55, -0.3, 0.0, 5.0]), mi.Float([0.3, -0.8, 0.0, 5.0]),
                         mi.Float([1.0, 1.0, 1.0, 1.0]))
    dirs = mi.Vector3f(mi.Float([0, 0, 0, 0]), mi.Float([0, 0, 0, 0]), mi.Float([-1, -1, 1, -1]))
    si = ms.mi_scene.ray_intersect(mi.Ray3f(origins, dirs))
    group = ms.group_index(si).numpy()
    kinds = [ms.groups[g].kind if g >= 0 else None for g in group]
    assert kinds == ["diffuse", "diffuse", "light", None]
    mesh, face = ms.source_faces(group, si.prim_index.numpy())
    assert list(mesh) == [0, 0, -1, -1]
    floor = scene.meshes[0]
    points = np.asarray(si.p.numpy())  # (3, 4)
    for k in range(2):
        p = points[:, k]
        tri = floor.vertices[floor.faces[face[k]]].astype(np.float64)
        lo, hi = tri.min(axis=0) - 1e-6, tri.max(axis=0) + 1e-6
        assert np.all(p >= lo) and np.all(p <= hi)


# --- per-face albedo through the aov integrator ------------------------------------------------


def test_per_face_albedo_reaches_the_albedo_aov():
    scene = _floor_scene([_rect_down(z=2.5, width=0.5, height=0.5, intensity=5.0)], split_albedo=True)
    ms = to_mitsuba(scene)
    res = 32
    sensor = mi.load_dict({
        "type": "perspective", "fov": 45.0,
        "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 1.5], target=[0, 0, 0], up=[0, 1, 0]),
        "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}},
        "sampler": {"type": "independent", "sample_count": 4},
    })
    integrator = mi.load_dict({"type": "aov", "aovs": "albedo:albedo"})
    image = np.asarray(mi.render(ms.mi_scene, sensor=sensor, integrator=integrator, spp=4))
    assert image.shape[:2] == (res, res) and image.shape[2] >= 3
    albedo = image[:, :, -3:]
    # world x of each pixel centre, from the sensor's own rays
    py, px = np.meshgrid(np.arange(res), np.arange(res), indexing="ij")
    uv = mi.Point2f(mi.Float(((px + 0.5) / res).ravel()), mi.Float(((py + 0.5) / res).ravel()))
    rays, _ = sensor.sample_ray(0.0, 0.5, uv, mi.Point2f(0.5, 0.5))
    t = -rays.o.z / rays.d.z
    x = (rays.o.x + t * rays.d.x).numpy().reshape(res, res)
    want = np.where(x[..., None] < 0, ALBEDO_LEFT, ALBEDO_RIGHT)
    away = np.abs(x) > 2.0 * 1.25 / res  # skip pixels that straddle the albedo boundary
    assert away.sum() > 0.8 * res * res
    assert (x < -0.1).sum() > 100 and (x > 0.1).sum() > 100
    np.testing.assert_allclose(albedo[away], want[away], atol=1e-3)


# --- lights: orientation, units, one-sidedness, black BSDF -------------------------------------


@pytest.mark.parametrize("kind", ["rect", "disk"])
def test_rect_and_disk_emit_down_and_are_black_from_behind(kind):
    light = Light("lamp", kind, transform=_pose(0.2, -0.1, 2.0), intensity=3.0, exposure=1.0,
                  color=(1.0, 0.5, 0.25), width=0.8, height=0.4, radius=0.3)
    ms = to_mitsuba(_floor_scene([light]))
    ray, si = _cast(ms, (0.25, -0.05, 0.5), (0, 0, 1))  # from the floor, up towards the light
    assert bool(si.is_valid()[0]) and abs(float(si.t[0]) - 1.5) < 1e-4
    assert ms.groups[int(ms.group_index(si).numpy()[0])].kind == "light"
    np.testing.assert_allclose(_emitted(ms, si), light.radiance(), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(si.n.numpy()).reshape(-1), [0, 0, -1], atol=1e-6)
    # the light's shape reflects nothing
    bsdf = si.bsdf(ray)
    wo = mi.Vector3f(0.0, 0.0, 1.0)
    assert float(np.abs(bsdf.eval(mi.BSDFContext(), si, wo).numpy()).max()) == 0.0
    assert float(np.abs(bsdf.eval_diffuse_reflectance(si).numpy()).max()) == 0.0
    # from above (behind), the same surface is black
    _, si_back = _cast(ms, (0.25, -0.05, 3.0), (0, 0, -1))
    assert bool(si_back.is_valid()[0]) and abs(float(si_back.t[0]) - 1.0) < 1e-4
    assert float(_emitted(ms, si_back).max()) == 0.0
    # the emitting area matches UsdLux
    shape = next(g for g in ms.groups if g.kind == "light").shape
    assert float(shape.surface_area()[0]) == pytest.approx(light.area(), rel=1e-5)


def test_rect_light_extent_follows_width_and_height_in_local_axes():
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # local X -> world Y
    light = Light("lamp", "rect", transform=_pose(0.0, 0.0, 2.0, rot), width=1.0, height=0.2, intensity=2.0)
    ms = to_mitsuba(_floor_scene([light]))
    _, inside = _cast(ms, (0.05, 0.45, 1.0), (0, 0, 1))  # world y = local x: inside the 1 m width
    _, outside = _cast(ms, (0.45, 0.05, 1.0), (0, 0, 1))  # world x = local −y: outside the 0.2 m height
    assert bool(inside.is_valid()[0]) and not bool(outside.is_valid()[0])


def test_tilted_rect_light_emits_along_its_local_minus_z():
    # rotate 90° about Y: local −Z -> world +X
    rot = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    light = Light("wall_panel", "rect", transform=_pose(0.0, 0.0, 1.0, rot), intensity=4.0)
    np.testing.assert_allclose(light.direction, [1, 0, 0], atol=1e-12)
    ms = to_mitsuba(_floor_scene([light]))
    _, front = _cast(ms, (1.0, 0.0, 1.0), (-1, 0, 0))
    _, back = _cast(ms, (-1.0, 0.0, 1.0), (1, 0, 0))
    np.testing.assert_allclose(_emitted(ms, front), light.radiance(), rtol=1e-5)
    assert float(_emitted(ms, back).max()) == 0.0


def test_normalized_light_radiance_is_intensity_over_area():
    light = _rect_down(width=2.0, height=0.5, intensity=10.0, normalize=True)
    assert light.radiance()[0] == pytest.approx(10.0)
    ms = to_mitsuba(_floor_scene([light]))
    _, si = _cast(ms, (0.0, 0.0, 0.5), (0, 0, 1))
    np.testing.assert_allclose(_emitted(ms, si), [10.0, 10.0, 10.0], rtol=1e-5)
    disk = Light("d", "disk", transform=_pose(0, 0, 2), radius=0.5, intensity=3.0, normalize=True)
    ms = to_mitsuba(_floor_scene([disk]))
    _, si = _cast(ms, (0.0, 0.0, 0.5), (0, 0, 1))
    np.testing.assert_allclose(_emitted(ms, si), 3.0 / (math.pi * 0.25) * np.ones(3), rtol=1e-5)


def test_sphere_light_emits_outward_only():
    light = Light("bulb", "sphere", transform=_pose(0.0, 0.0, 1.5), radius=0.2, intensity=7.0,
                  color=(1.0, 0.9, 0.8))
    ms = to_mitsuba(_floor_scene([light]))
    for direction in ((0, 0, 1), (1, 0, 0), (0, -1, 0)):
        # 2 mm off the axis: a ray exactly through a vertex of the tessellation (the pole) may slip
        # between its triangles on some CPUs (seen with Embree on one Xeon); t changes by < 1e-5
        side = np.cross(direction, (0.3, 0.5, 0.7))
        origin = np.array([0.0, 0.0, 1.5]) - 1.0 * np.asarray(direction) + 2e-3 * side / np.linalg.norm(side)
        ray, si = _cast(ms, origin, direction)
        # the light is a triangle mesh with the analytic sphere's area: its surface is within 1 % of r
        assert abs(float(si.t[0]) - 0.8) < 0.01 * 0.2
        np.testing.assert_allclose(_emitted(ms, si), light.radiance(), rtol=1e-5)
        bsdf = si.bsdf(ray)
        assert float(np.abs(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1)).numpy()).max()) == 0.0
    _, inner = _cast(ms, (0.0, 0.0, 1.5), (1, 0, 0))  # from the centre: the inside is black
    assert abs(float(inner.t[0]) - 0.2) < 0.01 * 0.2
    assert float(_emitted(ms, inner).max()) == 0.0


def _irradiance_by_light_sampling(ms, p, n, count: int = 200_000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    it = dr.zeros(mi.SurfaceInteraction3f, count)
    it.p = mi.Point3f(*[float(v) for v in p])
    it.n = mi.Normal3f(*[float(v) for v in n])
    it.sh_frame = mi.Frame3f(it.n)
    u = mi.Point2f(mi.Float(rng.random(count)), mi.Float(rng.random(count)))
    ds, weight = ms.mi_scene.sample_emitter_direction(it, u, True)
    cos = dr.maximum(dr.dot(ds.d, it.n), 0.0)
    return np.asarray((weight * cos).numpy()).reshape(3, count).mean(axis=1)  # Color3f -> (3, count)


def test_emissive_mesh_and_rect_light_give_the_analytic_irradiance():
    radiance = 5.0
    h = 1.0
    analytic = math.pi * radiance * 4.0 * corner_form_factor(0.5, 0.25, h)  # 1 × 0.5 centred above
    light = _rect_down(z=h, width=1.0, height=0.5, intensity=radiance)
    ms_light = to_mitsuba(Scene(lights=[light]))
    # the same rectangle as an emissive mesh facing down (CCW seen from below)
    verts = np.array([[-0.5, -0.25, h], [-0.5, 0.25, h], [0.5, 0.25, h], [0.5, -0.25, h]])
    panel = Mesh("strip", verts, [[0, 1, 2], [0, 2, 3]], np.tile([0, 0, -1.0], (4, 1)), "glow")
    ms_mesh = to_mitsuba(Scene(meshes=[panel], materials={"glow": Material("glow", emission=(radiance,) * 3)}))
    assert ms_mesh.stats["groups"]["emissive"] == 1 and ms_mesh.stats["emitters"] == 1
    for ms in (ms_light, ms_mesh):
        e = _irradiance_by_light_sampling(ms, (0, 0, 0), (0, 0, 1))
        np.testing.assert_allclose(e, analytic, rtol=0.02)


def test_emissive_mesh_reflects_with_its_albedo_and_groups_by_emission():
    glow = Material("glow", albedo=(0.3, 0.6, 0.9), emission=(2.0, 2.0, 2.0))
    glow2 = Material("glow2", albedo=(0.3, 0.6, 0.9), emission=(2.0, 2.0, 2.0))
    other = Material("other", albedo=(0.5, 0.5, 0.5), emission=(1.0, 0.0, 0.0))
    meshes = [_grid_floor("a", "glow", n=1), _grid_floor("b", "glow2", n=1, z=1.0), _grid_floor("c", "other", n=1,
                                                                                              z=2.0)]
    ms = to_mitsuba(Scene(meshes=meshes, materials={"glow": glow, "glow2": glow2, "other": other}))
    assert ms.stats["groups"]["emissive"] == 2 and ms.stats["emitters"] == 2 and ms.stats["bsdfs"] == 1
    ray, si = _cast(ms, (0.1, 0.1, 0.5), (0, 0, -1))
    np.testing.assert_allclose(_emitted(ms, si), [2, 2, 2], rtol=1e-6)
    np.testing.assert_allclose(si.bsdf(ray).eval_diffuse_reflectance(si).numpy().reshape(-1), glow.albedo, rtol=1e-6)


def test_distant_light_becomes_a_directional_emitter():
    sun = Light("sun", "distant", transform=_pose(0, 0, 0), intensity=1000.0, angle=0.53)
    ms = to_mitsuba(_floor_scene([sun]))
    assert ms.stats["emitters_by_kind"]["directional"] == 1 and ms.distant == [0]
    e = _irradiance_by_light_sampling(ms, (0, 0, 0.0), (0, 0, 1), count=16)
    np.testing.assert_allclose(e, sun.irradiance(), rtol=1e-5)


# --- shading normals ---------------------------------------------------------------------------


def test_shading_normal_is_the_geometric_normal_by_default():
    soup = TriSoup()
    add_cylinder(soup, (0.0, 0.0, 0.5), 0.3, 1.0)  # smooth vertex normals on the side
    m = soup.to_mesh("pot", "clay", "plant")
    scene = Scene(meshes=[m], materials={"clay": Material("clay")}, lights=[_rect_down(z=3.0)])
    directions = [(math.cos(a), math.sin(a), 0.0) for a in np.linspace(0.05, 6.2, 7)]
    for smooth in (False, True):
        ms = to_mitsuba(scene, vertex_normals=smooth)
        max_dev = 0.0
        for d in directions:
            _, si = _cast(ms, (-2 * d[0], -2 * d[1], 0.5), d)
            n = np.asarray(si.n.numpy()).reshape(-1)
            sh = np.asarray(si.sh_frame.n.numpy()).reshape(-1)
            max_dev = max(max_dev, float(np.abs(n - sh).max()))
        if smooth:
            assert max_dev > 1e-3  # smooth normals do differ from the facets
        else:
            assert max_dev < 1e-6


# --- bad input ---------------------------------------------------------------------------------


def test_degenerate_and_nonfinite_faces_are_dropped_with_warnings():
    good = _grid_floor("good", "m", n=2)  # 8 faces
    verts = np.array([[0, 0, 1], [1, 0, 1], [1, 1, 1], [2, 2, 1], [3, 3, 1], [np.nan, 0, 1], [0, 1, 1]], float)
    faces = np.array([[0, 1, 2],   # fine
                      [2, 3, 4],   # collinear: zero area
                      [0, 0, 1],   # repeated vertex
                      [0, 5, 1],   # NaN vertex
                      [0, 2, 6]])  # fine
    broken = Mesh("broken_mesh", verts, faces, np.tile([0, 0, 1.0], (7, 1)), "m")
    scene = Scene(meshes=[good, broken], materials={"m": Material("m")}, lights=[_rect_down(z=3.0)])
    with pytest.warns(ConversionWarning) as record:
        ms = to_mitsuba(scene)
    texts = [str(r.message) for r in record]
    assert any("broken_mesh" in t and "non-finite" in t for t in texts)
    assert any("broken_mesh" in t and "2 degenerate" in t for t in texts)
    st = ms.stats
    assert st["triangles_in"] == 13 and st["triangles"] == 10
    assert st["triangles_dropped_degenerate"] == 2 and st["triangles_dropped_nonfinite"] == 1
    assert len(st["warnings"]) == 2 and all("broken_mesh" in w for w in st["warnings"])
    diffuse = ms.groups[0]
    assert list(diffuse.source_face[diffuse.source_mesh == 1]) == [0, 4]
    shape = diffuse.shape
    bbox = shape.bbox()
    assert np.isfinite([bbox.min.x, bbox.min.y, bbox.min.z, bbox.max.x, bbox.max.y, bbox.max.z]).all()
    _, si = _cast(ms, (0.5, 0.2, 2.0), (0, 0, -1))  # the kept face of the broken mesh
    assert abs(float(si.t[0]) - 1.0) < 1e-5


def test_mesh_with_only_bad_faces_disappears():
    verts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    scene = Scene(meshes=[_grid_floor("ok", "m", n=1), Mesh("line", verts, [[0, 1, 2]], np.zeros((3, 3)), "m")],
                  materials={"m": Material("m")}, lights=[_rect_down()])
    with pytest.warns(ConversionWarning, match="'line'"):
        ms = to_mitsuba(scene)
    assert ms.stats["triangles"] == 2 and ms.stats["shapes"] == 2


def test_scene_without_emitters_raises_unless_allowed():
    dark = _floor_scene([_rect_down(intensity=0.0)])
    with pytest.raises(UsageError, match=r"scene has no emitters .*add a light or pass --allow-dark"):
        to_mitsuba(dark)
    with pytest.raises(UsageError, match="no emitters"):
        to_mitsuba(_floor_scene([]))
    ms = to_mitsuba(dark, allow_dark=True)
    assert ms.stats["emitters"] == 0
    assert ms.stats["groups"]["light"] == 1  # the switched-off panel still occludes
    _, si = _cast(ms, (0.0, 0.0, 1.0), (0, 0, 1))
    assert bool(si.is_valid()[0]) and float(_emitted(ms, si).max()) == 0.0
    # an emissive mesh alone is enough
    glow = Scene(meshes=[_grid_floor("g", "glow", n=1)], materials={"glow": Material("glow", emission=(1, 1, 1))})
    assert to_mitsuba(glow).stats["emitters"] == 1


def test_unknown_material_is_a_usage_error():
    scene = Scene(meshes=[_grid_floor("floor", "nope")], materials={}, lights=[_rect_down()])
    with pytest.raises(UsageError, match="'nope'"):
        to_mitsuba(scene)


# --- a scene as read from a Y-up USD stage -----------------------------------------------------


def test_scene_read_from_a_y_up_stage_converts():
    y_to_z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    # A Y-up floor (normal +Y) and a light pointing down (local −Z -> −Y), both in Y-up world
    # coordinates, brought to Z up as the reader does: geometry is canonical afterwards.
    verts_y = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], float)  # CCW seen from +Y
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    verts = verts_y @ y_to_z.T
    normals = np.tile([0.0, 1.0, 0.0], (4, 1)) @ y_to_z.T
    light_rot_y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # local −Z -> world −Y
    light_y = _pose(0.0, 2.0, 0.0, light_rot_y)
    to_z = np.eye(4)
    to_z[:3, :3] = y_to_z
    light = Light("/World/Lights/Key", "rect", transform=to_z @ light_y, intensity=6.0, width=0.5, height=0.5)
    np.testing.assert_allclose(light.direction, [0, 0, -1], atol=1e-12)
    mesh = Mesh("/World/Geo/Floor", verts, faces, normals, "/World/Looks/Grey")  # no exposed, no solids
    scene = Scene(meshes=[mesh], materials={"/World/Looks/Grey": Material("/World/Looks/Grey", (0.18, 0.18, 0.18))},
                  lights=[light], metadata={"source_up_axis": "Y", "source_meters_per_unit": 1.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConversionWarning)
        ms = to_mitsuba(scene)
    ray, si = _cast(ms, (0.3, -0.4, 1.0), (0, 0, -1))
    assert abs(float(si.t[0]) - 1.0) < 1e-5
    np.testing.assert_allclose(np.asarray(si.n.numpy()).reshape(-1), [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(si.bsdf(ray).eval_diffuse_reflectance(si).numpy().reshape(-1), [0.18] * 3, rtol=1e-6)
    _, up = _cast(ms, (0.0, 0.0, 0.5), (0, 0, 1))
    np.testing.assert_allclose(_emitted(ms, up), light.radiance(), rtol=1e-5)
    assert {s.id() for s in ms.mi_scene.shapes()} == {"diffuse", "light_0__World_Lights_Key"}
