"""gi_bench.meshfiles: glTF 2.0, OBJ + MTL and PLY files read into the scene model, and the tier test.

Files are written in tmp_path: glTF by hand (`GltfBuilder`: JSON with base64 or GLB buffers, so every value is
exact) or with trimesh's exporter, OBJ/MTL as text, PLY with trimesh. Expected values are computed by hand here
(the sRGB decoding formula, inverse-square falloff), not with the reader's helpers. The tier test renders the
furnace box (every inside face emitting L with albedo a: E = π L / (1 − a) = 2π) written as OBJ and as glTF.
"""

from __future__ import annotations

import base64
import io
import json
import math
import struct
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import trimesh
from helpers.cli import GI
from PIL import Image

from gi_bench.cli import main
from gi_bench.errors import UsageError
from gi_bench.meshfiles import POINT_LIGHT_RADIUS, MeshFileWarning, read_mesh_file
from gi_bench.pipeline.scene_files import read_scene_file
from gi_bench.scene import Material, Mesh, Scene


def srgb(c8: float) -> float:
    """The linear value of an 8-bit sRGB code (IEC 61966-2-1)."""
    c = c8 / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def read(path) -> Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshFileWarning)
        return read_mesh_file(path)


def png_bytes(pixels) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.asarray(pixels, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


class GltfBuilder:
    """A glTF 2.0 document written by hand: float32/uint32 accessors in one buffer, nodes in the default scene."""

    def __init__(self) -> None:
        self.doc: dict = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}], "nodes": [],
                          "meshes": [], "accessors": [], "bufferViews": []}
        self.blob = bytearray()

    def accessor(self, array, kind: str, component: int = 5126) -> int:
        arr = np.ascontiguousarray(array, np.float32 if component == 5126 else np.uint32)
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": arr.nbytes})
        self.blob += arr.tobytes()
        acc = {"bufferView": len(self.doc["bufferViews"]) - 1, "componentType": component, "type": kind,
               "count": int(arr.shape[0] if kind != "SCALAR" else arr.size)}
        if kind == "VEC3" and component == 5126:
            acc["min"], acc["max"] = arr.min(axis=0).tolist(), arr.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def mesh(self, positions, indices, name: str | None = None, material: int | None = None, normals=None,
             uvs=None, mode: int | None = None, **extra) -> int:
        attrs = {"POSITION": self.accessor(positions, "VEC3")}
        if normals is not None:
            attrs["NORMAL"] = self.accessor(normals, "VEC3")
        if uvs is not None:
            attrs["TEXCOORD_0"] = self.accessor(uvs, "VEC2")
        prim: dict = {"attributes": attrs, "indices": self.accessor(np.ravel(indices), "SCALAR", 5125), **extra}
        if material is not None:
            prim["material"] = material
        if mode is not None:
            prim["mode"] = mode
        mesh: dict = {"primitives": [prim]}
        if name:
            mesh["name"] = name
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def add(self, key: str, item: dict) -> int:
        self.doc.setdefault(key, []).append(item)
        return len(self.doc[key]) - 1

    def node(self, **fields) -> int:
        index = self.add("nodes", fields)
        self.doc["scenes"][0]["nodes"].append(index)
        return index

    def light(self, **fields) -> int:
        self.doc["extensionsUsed"] = ["KHR_lights_punctual"]
        lights = self.doc.setdefault("extensions", {}).setdefault("KHR_lights_punctual", {"lights": []})["lights"]
        lights.append(fields)
        return len(lights) - 1

    def image(self, pixels) -> int:
        uri = "data:image/png;base64," + base64.b64encode(png_bytes(pixels)).decode()
        return self.add("images", {"uri": uri})

    def save(self, path: Path) -> Path:
        doc = json.loads(json.dumps(self.doc))
        if path.suffix == ".glb":
            doc["buffers"] = [{"byteLength": len(self.blob)}]
            text = json.dumps(doc).encode()
            text += b" " * (-len(text) % 4)
            blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
            body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
            path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
        else:
            uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(self.blob)).decode()
            doc["buffers"] = [{"byteLength": len(self.blob), "uri": uri}]
            path.write_text(json.dumps(doc))
        return path


# A 2 m square in glTF's y = 0 plane, wound counter-clockwise seen from +Y (glTF's up): it faces up.
QUAD_Y_UP = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])


# --- frame and units ---------------------------------------------------------------------------


def test_gltf_y_up_quad_facing_plus_y_reads_facing_plus_z(tmp_path):
    g = GltfBuilder()
    m = g.mesh(QUAD_Y_UP, QUAD_FACES, name="floor", normals=np.tile([0, 1, 0], (4, 1)))
    g.node(name="raised", mesh=m, translation=[0.5, 2.0, -3.0])  # glTF (x, y, z) -> gi-bench (x, -z, y)
    g.node(name="mirrored", mesh=m, scale=[1, 1, -1])  # a negative determinant reverses the winding
    scene = read(g.save(tmp_path / "quad.gltf"))
    assert [mesh.name for mesh in scene.meshes] == ["raised", "mirrored"]
    raised, mirrored = scene.meshes
    np.testing.assert_allclose(raised.vertices.min(axis=0), [-0.5, 2.0, 2.0], atol=1e-6)
    np.testing.assert_allclose(raised.vertices.max(axis=0), [1.5, 4.0, 2.0], atol=1e-6)
    for mesh in scene.meshes:
        np.testing.assert_allclose(mesh.face_normals(), np.tile([0, 0, 1], (2, 1)), atol=1e-7)
        np.testing.assert_allclose(mesh.normals, np.tile([0, 0, 1], (len(mesh.normals), 1)), atol=1e-7)
    np.testing.assert_allclose(raised.face_areas().sum(), 4.0, rtol=1e-6)  # metres: no scaling
    np.testing.assert_allclose(mirrored.vertices[:, 2], 0.0, atol=1e-7)
    assert scene.metadata["source_up_axis"] == "Y" and scene.metadata["source_meters_per_unit"] == 1.0
    assert scene.metadata["reader_warnings"] == ["material 'default': primitives without a material read as "
                                                 "Lambertian, grey 0.5 (or their COLOR_0)"]


def test_obj_is_y_up_and_ply_is_z_up(tmp_path):
    obj = tmp_path / "quad.obj"
    obj.write_text("v -1 0 1\nv 1 0 1\nv 1 0 -1\nv -1 0 -1\nf 1 2 3 4\n")
    scene = read(obj)
    assert scene.metadata["source_up_axis"] == "Y"
    np.testing.assert_allclose(scene.meshes[0].face_normals(), np.tile([0, 0, 1], (2, 1)), atol=1e-7)
    # OBJ z = 1 -> gi-bench y = -1
    np.testing.assert_allclose(np.sort(scene.meshes[0].vertices[:, 1]), [-1, -1, -1, 1, 1, 1], atol=1e-7)

    ply = tmp_path / "quad.ply"  # the same coordinates as PLY: Z up, so the quad stands upright facing +Y
    ply.write_bytes(trimesh.Trimesh(QUAD_Y_UP, QUAD_FACES, process=False).export(file_type="ply"))
    scene = read(ply)
    assert scene.metadata["source_up_axis"] == "Z"
    np.testing.assert_allclose(scene.meshes[0].face_normals(), np.tile([0, 1, 0], (2, 1)), atol=1e-7)


# --- glTF materials, textures, lights -----------------------------------------------------------


def test_gltf_materials_read_exact_factors_and_emission(tmp_path):
    g = GltfBuilder()
    paint = g.add("materials", {"name": "paint", "pbrMetallicRoughness": {
        "baseColorFactor": [0.25, 0.5, 0.75, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0}})
    lamp = g.add("materials", {"name": "lamp", "emissiveFactor": [1.0, 0.5, 0.25],
                               "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}},
                               "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.1, 0.1, 1.0],
                                                        "metallicFactor": 0.3, "roughnessFactor": 0.4}})
    bare = g.add("materials", {"name": "bare"})  # the specification's defaults: white, metallic 1, roughness 1
    for k, mat in enumerate((paint, lamp, bare)):
        g.node(name=f"n{k}", mesh=g.mesh(QUAD_Y_UP + [0, k, 0], QUAD_FACES, material=mat))
    scene = read(g.save(tmp_path / "materials.glb"))
    assert scene.metadata["reader_warnings"] == []
    m = scene.materials
    assert m["paint"] == Material("paint", albedo=(0.25, 0.5, 0.75), emission=(0, 0, 0), roughness=1.0, metallic=0.0)
    assert not m["paint"].is_glossy
    assert m["lamp"].emission == (4.0, 2.0, 1.0)  # emissiveFactor × emissiveStrength, read as radiance
    assert m["lamp"].albedo == pytest.approx((0.1, 0.1, 0.1)) and m["lamp"].is_glossy
    assert (m["lamp"].roughness, m["lamp"].metallic) == (0.4, 0.3)
    assert m["bare"].albedo == (1.0, 1.0, 1.0) and (m["bare"].roughness, m["bare"].metallic) == (1.0, 1.0)
    assert [mesh.material for mesh in scene.meshes] == ["paint", "lamp", "bare"]


def test_gltf_base_colour_texture_is_srgb_decoded_per_face(tmp_path):
    # a 2×1 texture: texel A on the left, B on the right. glTF's uv has v = 0 at the top of the image.
    a, b = (200, 100, 50), (20, 60, 240)
    g = GltfBuilder()
    img = g.image([[a, b]])
    sampler = g.add("samplers", {"wrapS": 33071, "wrapT": 33071})
    tex = g.add("textures", {"source": img, "sampler": sampler})
    plain = g.add("materials", {"name": "plain", "pbrMetallicRoughness": {
        "baseColorFactor": [0.5, 1, 1, 1], "baseColorTexture": {"index": tex}, "metallicFactor": 0}})
    shifted = g.add("materials", {"name": "shifted", "pbrMetallicRoughness": {
        "baseColorFactor": [0.5, 1, 1, 1], "metallicFactor": 0,
        "baseColorTexture": {"index": tex, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0.0]}}}}})
    # every corner at texel A's centre: "plain" samples A, "shifted" (u + 0.5) samples B
    pos = np.array([[0, 0, 0], [1, 0, -1], [0, 0, -1], [1, 0, 0]], np.float32)
    faces = np.array([[0, 3, 1], [2, 0, 1]])
    uv = np.tile(np.float32([0.25, 0.5]), (4, 1))
    g.node(name="plain", mesh=g.mesh(pos, faces, material=plain, uvs=uv))
    g.node(name="shifted", mesh=g.mesh(pos + [0, 1, 0], faces, material=shifted, uvs=uv))
    scene = read(g.save(tmp_path / "texture.gltf"))
    lin_a = np.array([srgb(c) for c in a]) * [0.5, 1, 1]
    lin_b = np.array([srgb(c) for c in b]) * [0.5, 1, 1]
    plain_mesh, shifted_mesh = scene.meshes
    np.testing.assert_allclose(plain_mesh.face_albedo, np.tile(lin_a, (2, 1)), rtol=1e-5)
    np.testing.assert_allclose(shifted_mesh.face_albedo, np.tile(lin_b, (2, 1)), rtol=1e-5)  # offset u by 0.5
    # the material's albedo is the factor × the texture's mean
    np.testing.assert_allclose(scene.materials["plain"].albedo, (lin_a + lin_b) / 2, rtol=1e-5)


def test_gltf_vertex_colours_multiply_the_base_colour(tmp_path):
    g = GltfBuilder()
    tint = g.add("materials", {"name": "tint", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 1, 1, 1],
                                                                       "metallicFactor": 0}})
    colours = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.2, 0.4, 0.6]], np.float32)  # COLOR_0 is linear
    for k, mat in enumerate((tint, None)):
        mesh = g.mesh(QUAD_Y_UP + [0, k, 0], QUAD_FACES, material=mat)
        g.doc["meshes"][mesh]["primitives"][0]["attributes"]["COLOR_0"] = g.accessor(colours, "VEC3")
        g.node(name=f"n{k}", mesh=mesh)
    tinted, bare = read(g.save(tmp_path / "colours.glb")).meshes
    corners = np.array([colours[[0, 1, 2]].mean(axis=0), colours[[0, 2, 3]].mean(axis=0)])
    np.testing.assert_allclose(tinted.face_albedo, corners * [0.5, 1, 1], rtol=1e-6)
    np.testing.assert_allclose(bare.face_albedo, corners, rtol=1e-6)  # no material: COLOR_0 alone


def test_gltf_written_by_trimesh_reads_its_texture(tmp_path):
    texels = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [128, 128, 128]]], np.uint8)  # top row first
    material = trimesh.visual.material.PBRMaterial(name="checker", baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                                                   metallicFactor=0.0, roughnessFactor=1.0,
                                                   baseColorTexture=Image.fromarray(texels))
    # trimesh's uv has v = 0 at the bottom row: (0.25, 0.75) is the top-left texel, (0.75, 0.25) the bottom-right
    uv = np.array([[0.25, 0.75], [0.25, 0.75], [0.25, 0.75], [0.75, 0.25], [0.75, 0.25], [0.75, 0.25]])
    v = np.array([[0, 0, 0], [1, 0, -1], [1, 0, 0], [0, 0, 0], [0, 0, -1], [1, 0, -1]], float)
    mesh = trimesh.Trimesh(v, [[0, 2, 1], [3, 5, 4]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv, material=material))
    path = tmp_path / "checker.glb"
    path.write_bytes(trimesh.Scene(mesh).export(file_type="glb"))
    scene = read(path)
    (read_mesh,) = scene.meshes
    np.testing.assert_allclose(read_mesh.face_albedo, [[1, 0, 0], [srgb(128)] * 3], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(read_mesh.face_normals(), np.tile([0, 0, 1], (2, 1)), atol=1e-7)


def test_gltf_lights_convert_their_units(tmp_path):
    g = GltfBuilder()
    bulb = g.light(name="bulb", type="point", intensity=100.0, color=[1.0, 0.5, 0.25])
    sun = g.light(name="sun", type="directional", intensity=1000.0, color=[1.0, 0.9, 0.8])
    spot = g.light(name="spot", type="spot", intensity=50.0, range=10.0, spot={"outerConeAngle": 0.5})
    g.node(name="bulb_node", translation=[1.0, 2.0, 3.0], extensions={"KHR_lights_punctual": {"light": bulb}})
    s = math.sqrt(0.5)  # -90° about glTF's X: the light's -Z (glTF forward) turns to -Y, glTF's down
    g.node(name="sun_node", rotation=[-s, 0.0, 0.0, s], extensions={"KHR_lights_punctual": {"light": sun}})
    g.node(name="spot_node", extensions={"KHR_lights_punctual": {"light": spot}})
    with pytest.warns(MeshFileWarning) as record:
        scene = read_mesh_file(g.save(tmp_path / "lights.gltf"))
    lights = {lt.name: lt for lt in scene.lights}
    bulb_light = lights["bulb"]
    assert bulb_light.kind == "sphere" and bulb_light.radius == POINT_LIGHT_RADIUS
    np.testing.assert_allclose(bulb_light.position, [1.0, -3.0, 2.0])
    # a sphere of radiance L and radius r has intensity L·πr² in every direction: 100 cd × colour
    intensity = bulb_light.radiance() * math.pi * bulb_light.radius**2
    np.testing.assert_allclose(intensity, [100.0, 50.0, 25.0], rtol=1e-12)
    sun_light = lights["sun"]
    assert sun_light.kind == "distant"
    np.testing.assert_allclose(sun_light.irradiance(), [1000.0, 900.0, 800.0], rtol=1e-12)  # lux -> W·m⁻²
    np.testing.assert_allclose(sun_light.direction, [0, 0, -1], atol=1e-12)  # shining down in gi-bench's frame
    np.testing.assert_allclose(lights["spot"].radiance() * math.pi * POINT_LIGHT_RADIUS**2, [50.0] * 3, rtol=1e-12)
    messages = scene.metadata["reader_warnings"]
    assert [str(w.message) for w in record if w.category is MeshFileWarning] == messages
    spot_warnings = [w for w in messages if w.startswith("light 'spot' (node 'spot_node')")]
    assert len(spot_warnings) == 2  # the cone and the range
    assert any("outerConeAngle 0.5" in w and "point light" in w for w in spot_warnings)
    assert any("range 10" in w for w in spot_warnings)


def test_gltf_unsupported_features_warn_once_naming_the_element(tmp_path):
    g = GltfBuilder()
    glass = g.add("materials", {"name": "glass", "alphaMode": "BLEND", "doubleSided": True,
                                "normalTexture": {"index": 0},
                                "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}}})
    m = g.mesh(QUAD_Y_UP, QUAD_FACES, name="pane", material=glass)
    lines = g.mesh(QUAD_Y_UP, [0, 1, 1, 2], name="wire", mode=1)
    g.add("cameras", {"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}})
    g.node(name="window", mesh=m)
    g.node(name="edges", mesh=lines)
    g.node(name="cam", camera=0)
    g.add("animations", {"name": "spin", "channels": [], "samplers": []})
    scene = read(g.save(tmp_path / "unsupported.gltf"))
    messages = scene.metadata["reader_warnings"]
    glass_warnings = [w for w in messages if w.startswith("material 'glass': ")]
    assert len(glass_warnings) == 1, messages  # one warning per material, listing everything
    for needle in ("alphaMode BLEND", "doubleSided", "normalTexture", "KHR_materials_transmission"):
        assert needle in glass_warnings[0]
    assert any(w.startswith("node 'edges' mesh 'wire': mode LINES") for w in messages), messages
    assert any(w.startswith("node 'cam': camera") for w in messages), messages
    assert any(w.startswith("animation 'spin': not played") for w in messages), messages
    assert [mesh.name for mesh in scene.meshes] == ["window"]


# --- OBJ + MTL and PLY -------------------------------------------------------------------------


def test_obj_mtl_kd_ke_and_map_kd(tmp_path):
    a, b = (200, 100, 50), (20, 60, 240)
    Image.fromarray(np.array([[a, b]], np.uint8)).save(tmp_path / "wood.png")
    (tmp_path / "box.mtl").write_text(
        "newmtl wood\nKd 0.5 0.25 1.0\nmap_Kd wood.png\nKa 1 1 1\nNs 10\nKs 0 0 0\n\n"
        "newmtl lamp\nKd 0.2 0.4 0.6\nKe 3 2 1\nKs 0.5 0.5 0.5\nd 0.5\nmap_Bump bump.png\n\n"
        "newmtl hot\nKd 1.5 0.5 -0.1\n")
    (tmp_path / "box.obj").write_text(
        "mtllib box.mtl\n"
        "v 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\n"
        "vt 0.25 0.5\nvt 0.75 0.5\n"
        "usemtl wood\nf 1/1 2/1 3/1\nf 1/2 3/2 4/2\n"
        "usemtl lamp\nf 1 3 2\n"
        "usemtl hot\nf 1 4 3\n")
    scene = read(tmp_path / "box.obj")
    mats = scene.materials
    np.testing.assert_allclose(mats["lamp"].albedo, (0.2, 0.4, 0.6))
    assert mats["lamp"].emission == (3.0, 2.0, 1.0) and not mats["lamp"].is_glossy
    assert mats["hot"].albedo == (1.0, 0.5, 0.0)  # clipped to [0, 1]
    wood = next(m for m in scene.meshes if m.material == "wood")
    # OBJ's v = 0.5 is the middle row of a one-row image: texel A at u = 0.25, B at u = 0.75
    np.testing.assert_allclose(wood.face_albedo, [np.multiply([srgb(c) for c in a], [0.5, 0.25, 1.0]),
                                                  np.multiply([srgb(c) for c in b], [0.5, 0.25, 1.0])], rtol=1e-5)
    np.testing.assert_allclose(wood.face_normals(), np.tile([0, 0, 1], (2, 1)), atol=1e-7)
    messages = scene.metadata["reader_warnings"]
    lamp = [w for w in messages if w.startswith("material 'lamp': ")]
    assert len(lamp) == 1 and all(s in lamp[0] for s in ("Ks 0.5 0.5 0.5", "d 0.5", "map_Bump bump.png")), messages
    assert any(w.startswith("material 'hot': Kd outside [0, 1]") for w in messages), messages
    assert not any("'wood'" in w for w in messages), messages  # Ka, Ns and a black Ks change nothing


def test_ply_vertex_and_face_colours_are_srgb_decoded(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    colours = np.array([[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255], [128, 64, 32, 100]], np.uint8)
    path = tmp_path / "scan.ply"
    path.write_bytes(trimesh.Trimesh(v, QUAD_FACES, vertex_colors=colours, process=False).export(file_type="ply"))
    scene = read(path)
    (mesh,) = scene.meshes
    lin = np.array([[srgb(c) for c in rgb] for rgb in colours[:, :3]])
    np.testing.assert_allclose(mesh.face_albedo, [lin[[0, 1, 2]].mean(axis=0), lin[[0, 2, 3]].mean(axis=0)],
                               rtol=1e-5)
    np.testing.assert_allclose(mesh.face_normals(), np.tile([0, 0, 1], (2, 1)), atol=1e-7)  # Z up: unchanged
    assert scene.metadata["reader_warnings"] == ["mesh 'scan': alpha (transparency) is not supported; read as opaque"]

    faces_path = tmp_path / "faces.ply"
    face_colours = np.array([[255, 255, 255, 255], [64, 128, 192, 255]], np.uint8)
    faces_path.write_bytes(trimesh.Trimesh(v, QUAD_FACES, face_colors=face_colours, process=False)
                           .export(file_type="ply", encoding="ascii"))
    (mesh,) = read(faces_path).meshes
    np.testing.assert_allclose(mesh.face_albedo, [[1, 1, 1], [srgb(64), srgb(128), srgb(192)]], rtol=1e-5)


# --- bad files and the dispatcher ----------------------------------------------------------------


BAD_FILES = {
    "empty.glb": b"",
    "garbage.glb": b"\x00garbage" * 10,
    "truncated.glb": b"glTF\x02\x00\x00\x00\xff\x00\x00\x00\x40\x00\x00\x00JSON{\"asset\"",
    "notjson.gltf": b"{\"asset\": {\"version\": \"2.0\"}, ",
    "old.gltf": b"{\"asset\": {\"version\": \"1.0\"}}",
    "missing_bin.gltf": json.dumps({"asset": {"version": "2.0"}, "buffers": [{"uri": "absent.bin", "byteLength": 48}],
                                    "bufferViews": [{"buffer": 0, "byteLength": 36}],
                                    "accessors": [{"bufferView": 0, "componentType": 5126, "type": "VEC3",
                                                   "count": 3}],
                                    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]}).encode(),
    "bad_node.gltf": json.dumps({"asset": {"version": "2.0"}, "scenes": [{"nodes": [5]}], "nodes": []}).encode(),
    "binary.obj": b"\x00\x01\x02garbage",
    "bad_index.obj": b"v 1 2\nf 1 2 3\n",
    "garbage.ply": b"garbage",
    "no_x.ply": b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_are_one_line_usage_errors(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(BAD_FILES[name])
    with pytest.raises(UsageError) as info:
        read(path)
    message = str(info.value)
    assert message.startswith(f"cannot read {path}: ") and "\n" not in message and "; " in message, message


def test_missing_files_directories_and_other_extensions(tmp_path, capsys):
    with pytest.raises(UsageError, match="absent.obj: no such file"):
        read_scene_file(tmp_path / "absent.obj")
    for path, needle in ((tmp_path, "'\\(none\\)' is not a scene format"),
                         (tmp_path / "scene.fbx", "'.fbx' is not a scene format")):
        with pytest.raises(UsageError, match=needle) as info:
            read_scene_file(path)
        assert all(s in str(info.value) for s in (".usd ", ".usdz", ".gltf", ".glb", ".obj", ".ply")), info.value
    folder = tmp_path / "folder.obj"
    folder.mkdir()
    with pytest.raises(UsageError, match="is a directory"):
        read_scene_file(folder)
    # the command line: exit 2, one line, no traceback
    (tmp_path / "bad.glb").write_bytes(b"\x00garbage")
    assert main(["inspect", str(tmp_path / "bad.glb")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gi-bench: error: cannot read"), err


def test_dispatcher_reads_usd_and_mesh_files(tmp_path):
    from gi_bench.usd import write_usd

    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], np.float32)
    scene = Scene(meshes=[Mesh("tri", verts, [[0, 1, 2]], np.tile([0, 0, 1], (3, 1)), "m")],
                  materials={"m": Material("m", albedo=(0.3, 0.3, 0.3))})
    write_usd(scene, tmp_path / "tri.usda", provenance={})
    assert read_scene_file(tmp_path / "tri.usda").materials["m"].albedo == pytest.approx((0.3, 0.3, 0.3))
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n")
    with pytest.warns(MeshFileWarning, match="no material"):
        assert read_scene_file(tmp_path / "tri.obj").num_triangles == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_scene_file(tmp_path / "tri.obj", emit_warnings=False).metadata["reader_warnings"]


# --- the point light and the sun through Mitsuba -------------------------------------------------


def test_point_and_directional_light_irradiance_through_mitsuba(tmp_path):
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth

    g = GltfBuilder()
    floor = g.add("materials", {"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1],
                                                                         "metallicFactor": 0.0}})
    g.node(name="floor", mesh=g.mesh(QUAD_Y_UP * 20, QUAD_FACES, material=floor))
    bulb = g.light(name="bulb", type="point", intensity=10.0)
    sun = g.light(name="sun", type="directional", intensity=3.0)
    g.node(name="bulb", translation=[0.0, 1.0, 0.0], extensions={"KHR_lights_punctual": {"light": bulb}})
    # the sun 60° from the zenith, tilted towards glTF -Z (gi-bench +Y): cos = 0.5 on the floor; the bulb's
    # shadow falls 1.7 m from the query points (on y = 0)
    angle = -math.radians(30)  # about glTF's X: local -Z turns to (0, -cos 60°, -sin 60°), 60° from glTF's down
    rot_x = [math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2)]
    g.node(name="sun", rotation=rot_x, extensions={"KHR_lights_punctual": {"light": sun}})
    scene = read(g.save(tmp_path / "lights.glb"))
    sun_dir = next(lt for lt in scene.lights if lt.kind == "distant").direction
    np.testing.assert_allclose(-sun_dir[2], 0.5, atol=1e-9)
    rng = np.random.default_rng(4)
    xy = np.column_stack([rng.uniform(-1.5, 1.5, 12), rng.uniform(-1.5, 1.0, 12)])  # the shadow is at y = 1.73
    q = np.zeros((len(xy), 9), np.float32)
    q[:, :2], q[:, 5], q[:, 6:9] = xy, 1.0, 0.5
    gt = query_ground_truth(scene, q, ReferenceSettings(target_rel_error=0.01, min_spp=4096, max_spp=4096, seed=3))
    assert gt.keep.all()
    expected = 10.0 * 1.0 / (1.0 + (xy**2).sum(axis=1)) ** 1.5 + 3.0 * 0.5  # I·h/d³ + E·cos 60°
    ratio = gt.irradiance.astype(np.float64) / expected[:, None]
    ratio_se = gt.stderr.astype(np.float64) / expected[:, None]
    assert np.abs((ratio - 1) / ratio_se).max() < 4.5, (ratio, ratio_se)
    pooled, pooled_se = ratio[:, 0].mean(), math.sqrt((ratio_se[:, 0] ** 2).sum()) / len(ratio)
    # a tiny sphere light is a noisy emitter: 4096 samples (well under a second) so that a 3 % error would fail
    assert pooled_se < 0.03 / 4
    assert abs(pooled - 1) < 4 * pooled_se, (pooled, pooled_se)


# --- tier test: the furnace box as OBJ and as glTF gives 2π -----------------------------------------

CUBE = [((0, 0, -1), (0, 0, 1)), ((0, 0, 1), (0, 0, -1)), ((-1, 0, 0), (1, 0, 0)), ((1, 0, 0), (-1, 0, 0)),
        ((0, -1, 0), (0, 1, 0)), ((0, 1, 0), (0, -1, 0))]  # (centre, inward normal) of the [-1, 1]³ box's faces


def _tangents(n) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(n, float)
    u = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = u - n * (u @ n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def furnace_quads() -> list[np.ndarray]:
    """Six [4, 3] quads in gi-bench's frame, counter-clockwise seen from inside the box."""
    quads = []
    for c, n in CUBE:
        u, v = _tangents(n)
        c = np.asarray(c, float)
        quads.append(np.array([c - u - v, c + u - v, c + u + v, c - u + v]))
    return quads


def to_y_up(p: np.ndarray) -> np.ndarray:
    """gi-bench (x, y, z) -> a Y-up file's (x, z, -y), the inverse of the reader's frame change."""
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def furnace_queries(path: Path, per_face: int, rng) -> Path:
    rows = []
    for c, n in CUBE:
        u, v = _tangents(n)
        s = rng.uniform(-0.9, 0.9, (per_face, 2))
        p = np.asarray(c, float) + s[:, :1] * u + s[:, 1:] * v
        rows.append(np.column_stack([p, np.tile(n, (per_face, 1))]))
    rows = np.concatenate(rows).astype(np.float32)
    pq.write_table(pa.table({k: pa.array(rows[:, i]) for i, k in enumerate(("x", "y", "z", "nx", "ny", "nz"))}), path)
    return path


def write_furnace_obj(folder: Path, albedo: float, radiance: float) -> Path:
    (folder / "box.mtl").write_text(f"newmtl wall\nKd {albedo} {albedo} {albedo}\n"
                                    f"Ke {radiance} {radiance} {radiance}\n")
    lines = ["mtllib box.mtl", "o box", "usemtl wall"]
    for k, quad in enumerate(furnace_quads()):
        lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in to_y_up(quad)]
        lines.append("f " + " ".join(str(4 * k + i + 1) for i in range(4)))
    (folder / "box.obj").write_text("\n".join(lines) + "\n")
    return folder / "box.obj"


def write_furnace_glb(folder: Path, albedo: float, radiance: float) -> Path:
    """The furnace box exported by trimesh (which writes baseColorFactor in 8 bits: pick an albedo k/255)."""
    quads = furnace_quads()
    verts = to_y_up(np.concatenate(quads))
    faces = np.concatenate([[[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]] for k in range(6)])
    material = trimesh.visual.material.PBRMaterial(name="wall", baseColorFactor=[albedo, albedo, albedo, 1.0],
                                                   emissiveFactor=[radiance] * 3, metallicFactor=0.0,
                                                   roughnessFactor=1.0)
    mesh = trimesh.Trimesh(verts, faces, process=False, visual=trimesh.visual.TextureVisuals(material=material))
    path = folder / "box.glb"
    path.write_bytes(trimesh.Scene(mesh).export(file_type="glb"))
    return path


def _check_furnace(out: Path, expected: float) -> None:
    from gi_bench.dataset.io import read_ground_truth

    meta = json.loads((out / "meta.json").read_text())
    assert meta["references"]["estimators"]["probe"] == meta["references"]["queries_kept"] == 48, meta["references"]
    gt = read_ground_truth(out / "ground_truth.parquet")
    e = gt["irradiance"].astype(np.float64)
    se = gt["stderr"].astype(np.float64)
    pooled = e.mean()
    pooled_se = math.sqrt((se**2).sum()) / se.size
    assert pooled_se < 0.05 * expected / 4  # a 5 % error (an albedo or emission misread) would fail
    assert abs(pooled - expected) < 4 * pooled_se, (pooled, expected, pooled_se)
    assert np.abs((e - expected) / se).max() < 5


FURNACE_RENDER = ["--min-spp", "256", "--max-spp", "256", "--scene-points", "200", "--views", "0", "--seed", "1"]


def test_furnace_box_as_obj_gives_2_pi_through_the_command_line(tmp_path):
    box = write_furnace_obj(tmp_path, albedo=0.5, radiance=1.0)  # E = π·1 / (1 − 0.5)
    queries = furnace_queries(tmp_path / "q.parquet", 8, np.random.default_rng(0))
    out = tmp_path / "out"
    proc = subprocess.run([*GI, "render", str(box), "--out", str(out), "--queries", str(queries), *FURNACE_RENDER],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    _check_furnace(out, 2 * math.pi)


def test_furnace_box_as_gltf_gives_2_pi_and_inspects(tmp_path, capsys):
    box = write_furnace_glb(tmp_path, albedo=153 / 255, radiance=0.8)  # 153/255 = 0.6: E = π·0.8 / 0.4
    scene = read(box)
    assert scene.materials["wall"].albedo == pytest.approx((0.6, 0.6, 0.6), abs=1e-12)
    assert scene.materials["wall"].emission == pytest.approx((0.8, 0.8, 0.8), abs=1e-12)
    queries = furnace_queries(tmp_path / "q.parquet", 8, np.random.default_rng(1))
    out = tmp_path / "out"
    assert main(["render", str(box), "--out", str(out), "--queries", str(queries), *FURNACE_RENDER]) == 0
    assert "warning" not in capsys.readouterr().err
    _check_furnace(out, 2 * math.pi)

    proc = subprocess.run([*GI, "inspect", str(box)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "format     glb, Y up, metres (read as Z up)" in lines
    assert "triangles  12" in lines and "lights     0" in lines and "warnings   0" in lines
    assert "bounds     [-1.000, -1.000, -1.000] .. [1.000, 1.000, 1.000] m, Z up" in lines
