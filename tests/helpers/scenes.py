"""The box room of the render tests, 4 × 3 × 2.5 m (Z up, metres), in its two forms.

- ``box_room()``: a gi-bench ``Scene`` (a block on the floor, a rect light under the ceiling, a one-sided panel
  seen from behind) whose surfaces, normals and albedos are known exactly (``box_room_planes``);
- ``write_box_room(path)``: a USD file authored by hand with pxr (six walls, a RectLight under the ceiling, every
  surface ``WALL_ALBEDO``), optionally Y up in centimetres, with a glossy floor, unlit or with an unbound patch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gi_bench.scene import Box, Light, Material, Mesh, Room, Scene

ROOM = (4.0, 3.0, 2.5)
ALBEDO = {"floor": (0.3, 0.4, 0.5), "wall": (0.7, 0.6, 0.5), "ceiling": (0.8, 0.8, 0.8),
          "block": (0.5, 0.3, 0.2), "panel": (0.6, 0.6, 0.6)}  # the Scene's materials
WALL_ALBEDO = ALBEDO["wall"]  # every surface of the USD room
LIGHT_RADIANCE = 20.0  # both rooms' rect light
BLOCK_LO, BLOCK_HI = np.array([1.5, 1.8, 0.0]), np.array([2.5, 2.4, 0.8])  # the Scene's block
LIGHT_AT = (2.0, 1.5, 2.4)  # the centre of the USD room's RectLight


# --- as a gi-bench Scene -------------------------------------------------------------------------


def _quad(name: str, material: str, origin, u, v) -> Mesh:
    """The quad origin + [0,1]·u + [0,1]·v, facing cross(u, v)."""
    o, u, v = (np.asarray(a, float) for a in (origin, u, v))
    n = np.cross(u, v) / np.linalg.norm(np.cross(u, v))
    return Mesh(name, np.array([o, o + u, o + u + v, o + v]), [[0, 1, 2], [0, 2, 3]], np.tile(n, (4, 1)),
                material, category=material)


def box_room() -> Scene:
    """The box room as a gi-bench Scene: its meshes, materials (ALBEDO), the rect light, the room and the block."""
    X, Y, Z = ROOM
    lo, d = BLOCK_LO, BLOCK_HI - BLOCK_LO
    meshes = [
        _quad("floor", "floor", (0, 0, 0), (X, 0, 0), (0, Y, 0)),
        _quad("ceiling", "ceiling", (0, 0, Z), (0, Y, 0), (X, 0, 0)),
        _quad("wall_y0", "wall", (0, 0, 0), (0, 0, Z), (X, 0, 0)),
        _quad("wall_y1", "wall", (0, Y, 0), (X, 0, 0), (0, 0, Z)),
        _quad("wall_x0", "wall", (0, 0, 0), (0, Y, 0), (0, 0, Z)),
        _quad("wall_x1", "wall", (X, 0, 0), (0, 0, Z), (0, Y, 0)),
        _quad("block_top", "block", (lo[0], lo[1], d[2]), (d[0], 0, 0), (0, d[1], 0)),
        _quad("block_y0", "block", lo, (d[0], 0, 0), (0, 0, d[2])),
        _quad("block_y1", "block", (lo[0], lo[1] + d[1], 0), (0, 0, d[2]), (d[0], 0, 0)),
        _quad("block_x0", "block", lo, (0, 0, d[2]), (0, d[1], 0)),
        _quad("block_x1", "block", (lo[0] + d[0], lo[1], 0), (0, d[1], 0), (0, 0, d[2])),
        # one-sided, in the air, facing +x: the camera sees its back
        _quad("panel", "panel", (3.0, 0.5, 1.2), (0, 0.5, 0), (0, 0, 0.5)),
    ]
    tr = np.eye(4)
    tr[:3, 3] = (2.0, 1.5, Z - 0.05)
    light = Light("ceiling_light", "rect", tr, intensity=LIGHT_RADIANCE, width=1.0, height=0.6, room=0)
    return Scene(meshes=meshes, materials={k: Material(k, albedo=v) for k, v in ALBEDO.items()}, lights=[light],
                 rooms=[Room(0, 0.0, 0.0, X, Y, 0.0, Z)], solids=[Box(tuple((lo + BLOCK_HI) / 2), tuple(d / 2))],
                 metadata={"name": "box_room"})


def box_room_planes() -> list[tuple[np.ndarray, int, float, np.ndarray, np.ndarray, tuple]]:
    """(normal, axis, coordinate, lo, hi, albedo) of every query surface of the box room."""
    X, Y, Z = ROOM
    lo, hi = BLOCK_LO, BLOCK_HI
    e = np.eye(3)
    out = [(e[2], 2, 0.0, (0, 0, 0), (X, Y, 0), "floor"), (-e[2], 2, Z, (0, 0, Z), (X, Y, Z), "ceiling"),
           (e[1], 1, 0.0, (0, 0, 0), (X, 0, Z), "wall"), (-e[1], 1, Y, (0, Y, 0), (X, Y, Z), "wall"),
           (e[0], 0, 0.0, (0, 0, 0), (0, Y, Z), "wall"), (-e[0], 0, X, (X, 0, 0), (X, Y, Z), "wall"),
           (e[2], 2, hi[2], (lo[0], lo[1], hi[2]), hi, "block"), (-e[1], 1, lo[1], lo, (hi[0], lo[1], hi[2]), "block"),
           (e[1], 1, hi[1], (lo[0], hi[1], 0), hi, "block"), (-e[0], 0, lo[0], lo, (lo[0], hi[1], hi[2]), "block"),
           (e[0], 0, hi[0], (hi[0], lo[1], 0), hi, "block")]
    return [(n, a, c, np.asarray(lo_, float), np.asarray(hi_, float), ALBEDO[m]) for n, a, c, lo_, hi_, m in out]


# --- as a USD file authored by hand --------------------------------------------------------------


def _room_quads() -> list[tuple[str, list[tuple[float, float, float]]]]:
    """The six inward-facing walls (Z up, metres); counter-clockwise seen from inside."""
    x, y, h = ROOM
    return [
        ("floor", [(0, 0, 0), (x, 0, 0), (x, y, 0), (0, y, 0)]),
        ("ceiling", [(0, 0, h), (0, y, h), (x, y, h), (x, 0, h)]),
        ("wall_south", [(0, 0, 0), (0, 0, h), (x, 0, h), (x, 0, 0)]),
        ("wall_north", [(0, y, 0), (x, y, 0), (x, y, h), (0, y, h)]),
        ("wall_west", [(0, 0, 0), (0, y, 0), (0, y, h), (0, 0, h)]),
        ("wall_east", [(x, 0, 0), (x, 0, h), (x, y, h), (x, y, 0)]),
    ]


def write_box_room(path: Path, y_up_cm: bool = False, light: bool = True, glossy_floor: bool = False,
                   unbound_patch: bool = False) -> Path:
    """A closed box room with a RectLight under its ceiling, written with pxr directly.

    y_up_cm: author it Y up in centimetres (every coordinate ×100, Z-up (X, Y, Z) stored as
    (X, Z, −Y), the light turned by −90° about X so that its −Z still points down), which
    gi-bench must read back as the very same scene.
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

    scale = 100.0 if y_up_cm else 1.0

    def frame(p):
        X, Y, Z = p
        return Gf.Vec3f(*(scale * c for c in ((X, Z, -Y) if y_up_cm else (X, Y, Z))))

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if y_up_cm else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01 if y_up_cm else 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Room").GetPrim())

    def material(name: str, lambertian: bool) -> UsdShade.Material:
        mat = UsdShade.Material.Define(stage, f"/Room/Looks/{name}")
        shader = UsdShade.Shader.Define(stage, f"/Room/Looks/{name}/Surface")
        shader.CreateIdAttr("UsdPreviewSurface")
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*WALL_ALBEDO))
        if lambertian:  # UsdPreviewSurface's Lambertian pattern
            shader.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
            shader.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0, 0, 0))
            shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
        mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
        return mat

    walls = material("walls", lambertian=True)
    shiny = material("shiny", lambertian=False) if glossy_floor else walls
    quads = _room_quads()
    groups = [("shell", quads[1:], walls), ("floor", quads[:1], shiny)]
    for name, faces, mat in groups:
        mesh = UsdGeom.Mesh.Define(stage, f"/Room/Geometry/{name}")
        mesh.CreatePointsAttr([frame(p) for _, quad in faces for p in quad])
        mesh.CreateFaceVertexCountsAttr([4] * len(faces))
        mesh.CreateFaceVertexIndicesAttr(list(range(4 * len(faces))))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    if unbound_patch:  # a small floating quad without material: the reader warns about it
        patch = UsdGeom.Mesh.Define(stage, "/Room/Geometry/patch")
        patch.CreatePointsAttr([frame(p) for p in [(1, 1, 1), (1.2, 1, 1), (1.2, 1.2, 1), (1, 1.2, 1)]])
        patch.CreateFaceVertexCountsAttr([4])
        patch.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        patch.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if light:
        rect = UsdLux.RectLight.Define(stage, "/Room/Lights/panel")
        rect.CreateWidthAttr(1.0 * scale)
        rect.CreateHeightAttr(0.5 * scale)
        rect.CreateIntensityAttr(LIGHT_RADIANCE)
        rect.CreateNormalizeAttr(False)
        xf = UsdGeom.Xformable(rect.GetPrim())
        xf.AddTranslateOp().Set(Gf.Vec3d(*frame(LIGHT_AT)))
        if y_up_cm:
            xf.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    return path
