"""OpenUSD stage (ours or anyone's) -> Scene in gi-bench's frame (Z up, metres, triangles).

What is read, and how:

- The composed stage: references, payloads (all loaded), the selected variants, and
  instancing (instance proxies are traversed, so every instance contributes its geometry
  at its own transform). Prims that are inactive, invisible or of purpose guide/proxy are
  skipped (render purpose view), with a warning for the last two. An attribute or xform
  with time samples but no default value is read at its earliest sample (warned).
- UsdGeom.PointInstancer: every shown instance (``invisibleIds`` and inactive ids left out)
  of its ``prototypes`` contributes the meshes of the prototype's subtree, at
  ``instancer world · translate(position) · rotate(orientation) · scale · prototype root's
  own transform · the mesh's transform below the root`` (``orientationsf`` preferred to the
  half-precision ``orientations``; quaternions normalised; velocities ignored: the default
  time). Nested PointInstancers inside prototypes are expanded the same way; a prototype's
  meshes are read once (materials bound inside it included) and placed per instance, and
  a mesh instance is named after its prototype mesh (made unique). Prototypes, and
  everything below an instancer, are not read as stand-alone geometry; an invisible
  prototype root hides its instances (its ancestors' visibility does not). Lights in
  prototypes are not read (one warning per instancer); positions, orientations, scales or
  ids whose count differs from ``protoIndices``, out-of-range ``protoIndices`` and missing
  prototypes are warned and the affected attribute or instances skipped.
- Frame: every position goes through the prim's world transform at the default time code,
  then the stage's up axis (Y up -> Z up by ``(x, y, z) -> (x, -z, y)``) and
  ``metersPerUnit`` (scaled to metres). Normals go through the inverse transpose. A
  negative-determinant transform and ``orientation = leftHanded`` each flip the winding.
- UsdGeom.Mesh polygons are triangulated as fans ``(v0, vk, vk+1)`` around their first
  vertex, which is exact for convex (and star-shaped from v0) polygons only; faces with
  fewer than 3 vertices and ``holeIndices`` faces are dropped (with a warning).
- Subdivision surfaces (``subdivisionScheme`` catmullClark, loop or bilinear) are refined
  ``subdivision_level`` times (`read_usd`'s keyword, default ``DEFAULT_SUBDIVISION_LEVEL``
  = 2: 16x the cage's faces; 0 reads the control cage) by `gi_bench.usd.subdivision`
  (uniform refinement with OpenSubdiv's rules: creases and corners with their sharpness,
  ``interpolateBoundary`` edgeAndCorner or edgeOnly, hole faces refined with the surface
  and then cut out, non-manifold edges sharp), then triangulated. Primvars follow the
  refinement (vertex: the smooth rules; varying and faceVarying: linearly inside each
  face; uniform and GeomSubset membership: inherited from the cage face); authored normals
  are not used (the USD spec: a subdivision surface defines its own), the refined mesh gets
  smooth area-weighted vertex normals. Warned: interpolateBoundary ``none`` (refined as
  edgeAndCorner), triangleSubdivisionRule ``smooth`` (the catmullClark rule used),
  non-triangles of a loop mesh (fan-triangulated first), malformed creases or corners
  (ignored), faces repeating a vertex (left out), an indexed faceVarying primvar without
  ``faceVaryingLinearInterpolation = all`` (interpolated linearly), an unknown scheme (its
  cage read).
- Normals: ``primvars:normals`` (preferred, indexed allowed) or ``normals`` with any
  interpolation. Vertex/varying/constant normals keep the vertex layout; faceVarying and
  uniform normals unweld the mesh into one vertex per face corner; without normals the
  mesh is unwelded the same way and each corner gets its polygon's flat normal. The
  winding is the truth for the front side: a vertex normal opposite to its faces'
  area-weighted normal is flipped, and faces whose corners still disagree get their own
  vertices with the flat normal (the scene.py rule).
- Materials: the bound material for the ``full`` purpose, as a renderer computes it, falling
  back to the all-purpose binding (UsdShade.MaterialBindingAPI.ComputeBoundMaterial; a
  ``preview``-only binding is ignored; GeomSubset bindings split a mesh into one Mesh per
  material) and its universal-context UsdPreviewSurface. ``diffuseColor`` may be a value, a
  ``UsdPrimvarReader_float3`` (the named primvar, any interpolation) or a ``UsdUVTexture``
  (OpenEXR and Radiance .hdr through `gi_bench.usd.images`, read as linear; other formats with
  Pillow; through the asset resolver, so relative to the layer that authored ``inputs:file`` and inside .usdz
  packages; scale/bias; sRGB decoded when ``sourceColorSpace`` is sRGB, or auto with 8-bit
  data; wrap repeat/clamp/mirror/black; st from a ``UsdPrimvarReader_float2``, optionally
  through ``UsdTransform2d``; an unconnected st samples at its constant value, warned). A
  texture that cannot be loaded gives its authored ``inputs:fallback``, else a neutral
  value (grey 0.5 for albedo, 0 for emission) rather than the spec's black (warned).
  Spatially varying albedo becomes ``Mesh.face_albedo``: per triangle, the mean of the
  values at its three corners (for a texture: bilinear samples at the three corner UVs and
  at the centroid UV, averaged). ``Material.albedo`` is then the reader fallback or the
  texture mean. The Lambertian pattern (``useSpecularWorkflow = 1`` with black
  ``specularColor``) reads as ``roughness = metallic = None``. Emission, roughness and
  metallic are per material; a textured one is reduced to the texture mean (warned).
  No material: ``displayColor`` is the albedo; neither: grey 0.5 (warned).
- Lights: UsdLux Rect/Disk/Sphere/Distant/DomeLight and DomeLight_1. ``Light.transform`` is the
  rigid part of the world transform; its scale goes into width/height/radius (a non-uniform
  scale or a shear is warned). Radiance follows the UsdLux rule, so a non-normalized light
  keeps its radiance and a normalized one divides by its world-space area. A dome's radiance is
  ``intensity · 2^exposure · color`` times its ``inputs:texture:file`` when one is given
  (``latlong`` or ``automatic`` format: OpenEXR, Radiance .hdr, or 8-bit images sRGB-decoded;
  another format, a missing or unreadable file: a constant dome, warned), in the OpenEXR
  latitude-longitude convention of `gi_bench.scene.Light`. Orientation as UsdLux says: a
  DomeLight's top pole is its local +Y; a DomeLight_1 is first turned +90° about X (Y to Z)
  when ``poleAxis`` is ``Z``, or ``scene`` (the fallback) on a Z-up stage; then its world
  transform (and the stage's up-axis conversion) applies. Mitsuba renders one environment, so
  a second dome is skipped by the conversion (warned).
- Cameras: UsdGeom.Camera (perspective) -> scene.Camera (pinhole: position, view axis, up, the
  vertical field of view 2·atan(verticalAperture / 2·focalLength)); per camera,
  ``scene.metadata["stage_cameras"]`` keeps its prim, clipping range in metres and aperture
  aspect ratio for the views (fStop depth of field is warned).

Everything skipped or approximated produces a warning ``"<prim path>: <what>"``, emitted
as `UsdReadWarning` and collected in ``scene.metadata["reader_warnings"]``. Files written
by `gi_bench.usd.write_usd` (``gibench:scene`` in customLayerData) restore names,
categories, rooms, exposed masks, openings, solids, cameras and metadata exactly, with the
vertex layout untouched.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gi_bench.errors import UsageError
from gi_bench.scene import Ball, Box, Camera, Cylinder, Light, Material, Mesh, Opening, Room, Scene
from gi_bench.usd import images
from gi_bench.usd.subdivision import (
    BOUNDARY_RULES,
    DEFAULT_SUBDIVISION_LEVEL,
    MAX_SUBDIVISION_LEVEL,
    SCHEMES,
    Refinement,
    degenerate_faces,
    refine,
    vertex_normals,
)
from gi_bench.usd.writer import SCENE_KEY, unique_name

try:
    from pxr import Ar, Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdShade
except ImportError as exc:  # pragma: no cover - exercised only without usd-core
    raise ImportError("gi_bench.usd needs OpenUSD's Python bindings: pip install usd-core") from exc


class UsdReadWarning(UserWarning):
    """Something in a USD stage was skipped or approximated while reading it."""


DEFAULT_ALBEDO = (0.5, 0.5, 0.5)
# UsdPreviewSurface fallbacks (the spec's input defaults)
_PS_DIFFUSE = (0.18, 0.18, 0.18)
_PS_ROUGHNESS = 0.5
_PS_METALLIC = 0.0

# (x, y, z) in a Y-up stage -> (x, -z, y) in Z up: a rotation by +90 degrees about X.
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def read_usd(path: str | Path, subdivision_level: int = DEFAULT_SUBDIVISION_LEVEL) -> Scene:
    """Read a USD stage into a `Scene` (see the module docstring for every rule).

    ``subdivision_level``: how many times meshes with a ``subdivisionScheme`` (catmullClark,
    loop, bilinear) are refined before triangulation; 0 reads their control cages.

    Raises `UsageError` (one line naming the file, the problem and the fix) for a missing
    file, a directory, or a file that is not USD or is corrupt.
    """
    path = Path(path)
    if (isinstance(subdivision_level, bool) or not isinstance(subdivision_level, (int, np.integer))
            or not 0 <= subdivision_level <= MAX_SUBDIVISION_LEVEL):
        raise UsageError(f"subdivision level must be an integer in [0, {MAX_SUBDIVISION_LEVEL}], got "
                         f"{subdivision_level!r}; pass e.g. {DEFAULT_SUBDIVISION_LEVEL} (0 reads the control cages)")
    stage = open_stage(path)
    reader = _Reader(stage, path, int(subdivision_level))
    try:
        return reader.read()
    except Tf.ErrorException as exc:
        raise UsageError(f"cannot read {path}: the file is corrupt ({_tf_summary(exc)}); "
                         "re-export or re-download it") from exc
    except (TypeError, ValueError, LookupError, ArithmeticError) as exc:
        # an attribute authored with the wrong type or shape (a string where the schema has floats,
        # an unregistered value type, ...): one line naming the prim instead of a traceback
        msg = " ".join(str(exc).split())[:200] or "no message"
        raise UsageError(f"cannot read {path}: prim {reader.current_prim} has a value of the wrong type or shape "
                         f"({type(exc).__name__}: {msg}); author it with its schema's type or re-export the "
                         "file") from exc


def open_stage(path: str | Path) -> Usd.Stage:
    """Open a USD stage with every payload loaded, turning failures into `UsageError`."""
    path = Path(path)
    if not path.exists():
        raise UsageError(f"cannot read {path}: no such file; check the path")
    if path.is_dir():
        raise UsageError(f"cannot read {path}: it is a directory, not a USD file; "
                         "pass the .usd/.usda/.usdc/.usdz file itself")
    ident = str(path.resolve())
    try:
        # A layer still held from an earlier read would be served stale from the registry.
        cached = Sdf.Layer.Find(ident)
        if cached is not None:
            cached.Reload()
        stage = Usd.Stage.Open(ident, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise UsageError(f"cannot read {path}: not a readable USD file ({_tf_summary(exc)}); "
                         "pass a valid .usd/.usda/.usdc/.usdz file or re-export it") from exc
    if stage is None:
        raise UsageError(f"cannot read {path}: OpenUSD could not open it; "
                         "pass a valid .usd/.usda/.usdc/.usdz file or re-export it")
    return stage


def _tf_summary(exc: Exception) -> str:
    """The first OpenUSD error message of a Tf.ErrorException, shortened to one line."""
    try:
        text = str(exc)
    except UnicodeDecodeError:  # the message quotes bytes of the file that are not UTF-8
        return "an error message that is not UTF-8 (the file holds invalid bytes)"
    found = re.findall(r" : '(.*?)'\s*$", text, flags=re.MULTILINE)
    msg = found[0] if found else text.strip().splitlines()[0] if text.strip() else "unknown error"
    msg = " ".join(msg.split())
    return msg if len(msg) <= 200 else msg[:197] + "..."


# --- small numpy helpers ------------------------------------------------------------------


def _normalize(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _face_normals_raw(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[F, 3] float64 area-weighted (unnormalised, twice the area) face normals."""
    v = verts.astype(np.float64)
    return np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])


def _f32(value: Any) -> float:
    """A float32 attribute value as the shortest decimal that rounds to it (0.8f -> 0.8)."""
    # format_float_scientific(unique=True) ignores global print options (which other libraries change)
    return float(np.format_float_scientific(np.float32(value), unique=True))


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def fan_triangulate(counts: np.ndarray, keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given their vertex counts.

    Returns ``corners`` [T, 3] (indices into the face-vertex list) and ``poly`` [T] (the
    polygon of each triangle). ``keep`` masks the polygons to triangulate (those with at
    least 3 vertices are always required).
    """
    counts = np.asarray(counts, np.int64)
    offsets = np.zeros(len(counts), np.int64)
    if len(counts) > 1:
        np.cumsum(counts[:-1], out=offsets[1:])
    mask = counts >= 3 if keep is None else keep & (counts >= 3)
    poly = np.nonzero(mask)[0]
    ntri = counts[poly] - 2
    tri_poly = np.repeat(poly, ntri)
    first = np.repeat(np.cumsum(ntri) - ntri, ntri)
    k = np.arange(int(ntri.sum()), dtype=np.int64) - first + 1
    base = offsets[tri_poly]
    corners = np.stack([base, base + k, base + k + 1], axis=1)
    return corners, tri_poly


def make_normals_agree(verts: np.ndarray, faces: np.ndarray, normals: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Make vertex normals lie in the hemisphere of every face's winding normal.

    Vertex normals that are zero or point away from the area-weighted normal of their faces
    are replaced/flipped; faces whose corners still disagree get their own three vertices
    with the flat face normal. Returns (verts, faces, normals, flipped, unwelded_faces);
    the inputs come back unchanged (same objects) when they already agree.
    """
    if len(faces) == 0:
        return verts, faces, normals, 0, 0
    raw = _face_normals_raw(verts, faces)
    valid = np.linalg.norm(raw, axis=1) > 0
    n64 = normals.astype(np.float64)
    dots = np.einsum("fkc,fc->fk", n64[faces], raw)
    bad = (dots <= 0) & valid[:, None]
    if not bad.any():
        return verts, faces, normals, 0, 0
    flat_idx = faces.reshape(-1)
    acc = np.stack([np.bincount(flat_idx, weights=np.repeat(raw[:, c], 3), minlength=len(verts))
                    for c in range(3)], axis=1)
    vdot = np.einsum("vc,vc->v", n64, acc)
    length = np.linalg.norm(n64, axis=1)
    fix_zero = (length == 0) & (np.linalg.norm(acc, axis=1) > 0)
    flip = (vdot < 0) & ~fix_zero
    n64 = n64.copy()
    n64[flip] = -n64[flip]
    n64[fix_zero] = _normalize(acc[fix_zero])
    dots = np.einsum("fkc,fc->fk", n64[faces], raw)
    bad_faces = np.nonzero(((dots <= 0) & valid[:, None]).any(axis=1))[0]
    faces = faces.copy()
    if len(bad_faces):
        nb = len(bad_faces)
        extra_v = verts[faces[bad_faces]].reshape(-1, 3)
        extra_n = np.repeat(_normalize(raw[bad_faces]), 3, axis=0)
        faces[bad_faces] = len(verts) + np.arange(3 * nb).reshape(nb, 3)
        verts = np.concatenate([verts, extra_v.astype(verts.dtype)])
        n64 = np.concatenate([n64, extra_n])
    return verts, faces, n64.astype(np.float32), int(flip.sum() + fix_zero.sum()), int(len(bad_faces))


# --- textures -----------------------------------------------------------------------------


@dataclass
class _Image:
    """Texture pixels as float [H, W, 4] (RGBA, not yet colour-decoded), and bit depth."""

    pixels: np.ndarray
    bits: int


def _load_image(source: Any) -> _Image:
    """Texture pixels of a byte stream: OpenEXR and Radiance .hdr (`gi_bench.usd.images`, linear float, reported
    as 32 bits so that ``auto`` reads them raw), else whatever Pillow reads."""
    from PIL import Image

    data = source.getvalue() if isinstance(source, io.BytesIO) else None
    if data is not None and (images.is_exr(data) or images.is_rgbe(data)):
        arr = images.read_exr_bytes(data) if images.is_exr(data) else images.read_rgbe_bytes(data)
        out = np.ones(arr.shape[:2] + (4,), np.float32)
        out[:, :, :arr.shape[2]] = arr
        return _Image(out, 32)
    with Image.open(source) as im:
        im.load()
        mode = im.mode
        if mode.startswith("I;16"):
            arr = np.asarray(im, dtype=np.uint16).astype(np.float32) / 65535.0
            bits = 16
        elif mode == "I":
            raw = np.asarray(im, dtype=np.int64)
            arr = raw.astype(np.float32) / (65535.0 if raw.max(initial=0) > 255 else 255.0)
            bits = 16
        elif mode == "F":
            arr = np.asarray(im, dtype=np.float32)
            bits = 32
        else:
            has_alpha = mode in ("RGBA", "LA", "PA", "La", "RGBa") or "transparency" in im.info
            if mode in ("L", "LA", "1"):
                arr = np.asarray(im.convert("LA" if has_alpha else "L"), dtype=np.float32) / 255.0
            else:
                arr = np.asarray(im.convert("RGBA" if has_alpha else "RGB"), dtype=np.float32) / 255.0
            bits = 8
    if arr.ndim == 2:
        arr = arr[:, :, None]
    h, w, c = arr.shape
    out = np.ones((h, w, 4), np.float32)
    if c in (1, 2):
        out[:, :, :3] = arr[:, :, :1]
        if c == 2:
            out[:, :, 3] = arr[:, :, 1]
    else:
        out[:, :, :3] = arr[:, :, :3]
        if c >= 4:
            out[:, :, 3] = arr[:, :, 3]
    return _Image(out, bits)


def _wrap_index(i: np.ndarray, n: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Wrapped integer texel indices and a mask of texels that exist (False for 'black')."""
    if mode == "clamp":
        return np.clip(i, 0, n - 1), np.ones(i.shape, bool)
    if mode == "mirror":
        period = 2 * n
        m = np.mod(i, period)
        return np.where(m < n, m, period - 1 - m), np.ones(i.shape, bool)
    if mode == "black":
        inside = (i >= 0) & (i < n)
        return np.clip(i, 0, n - 1), inside
    return np.mod(i, n), np.ones(i.shape, bool)


def sample_bilinear(pixels: np.ndarray, uv: np.ndarray, wrap_s: str = "repeat", wrap_t: str = "repeat"
                    ) -> np.ndarray:
    """Bilinear lookup of [H, W, C] ``pixels`` at [K, 2] texture coordinates.

    USD's st has t = 0 at the bottom row of the image; texel centres are at (i + 0.5) / W.
    """
    h, w = pixels.shape[:2]
    x = uv[:, 0].astype(np.float64) * w - 0.5
    y = (1.0 - uv[:, 1].astype(np.float64)) * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    xa, ma = _wrap_index(x0, w, wrap_s)
    xb, mb = _wrap_index(x0 + 1, w, wrap_s)
    ya, na = _wrap_index(y0, h, wrap_t)
    yb, nb = _wrap_index(y0 + 1, h, wrap_t)

    def tex(yy, xx, mask):
        return pixels[yy, xx].astype(np.float64) * mask[:, None]

    top = tex(ya, xa, ma & na) * (1 - fx) + tex(ya, xb, mb & na) * fx
    bottom = tex(yb, xa, ma & nb) * (1 - fx) + tex(yb, xb, mb & nb) * fx
    return top * (1 - fy) + bottom * fy


# --- per-mesh context for primvar lookups ---------------------------------------------------


@dataclass
class _MeshContext:
    prim: Usd.Prim
    path: str
    counts: np.ndarray        # [P] vertices per polygon
    fvi: np.ndarray           # [C] face-vertex indices
    corners: np.ndarray       # [T, 3] triangle corners (indices into fvi)
    tri_poly: np.ndarray      # [T] polygon of each triangle
    num_points: int
    # a subdivision surface: counts..num_points are the refined mesh's, primvars are the cage's
    refinement: Refinement | None = None

    def expected_count(self, interp: str) -> int | None:
        """How many values a primvar of interpolation `interp` needs on this mesh (None: unknown)."""
        r = self.refinement
        return {
            UsdGeom.Tokens.constant: 1,
            UsdGeom.Tokens.uniform: len(self.counts) if r is None else r.cage_faces,
            UsdGeom.Tokens.vertex: self.num_points if r is None else r.cage_points,
            UsdGeom.Tokens.varying: self.num_points if r is None else r.cage_points,
            UsdGeom.Tokens.faceVarying: len(self.fvi) if r is None else r.cage_corners,
        }.get(interp)


_CHANNELS = {"rgb": (0, 1, 2), "r": (0, 0, 0), "g": (1, 1, 1), "b": (2, 2, 2), "a": (3, 3, 3),
             "rgba": (0, 1, 2)}


class _Source:
    """A shader input's value as a function of the surface point."""

    def mean(self) -> np.ndarray:
        raise NotImplementedError

    def per_face(self, reader: _Reader, ctx: _MeshContext, sel: np.ndarray) -> np.ndarray | None:
        """[T, n] values of the selected triangles, or None when constant (use `mean`)."""
        return None


@dataclass
class _Const(_Source):
    value: np.ndarray

    def mean(self) -> np.ndarray:
        return self.value


@dataclass
class _PrimvarSource(_Source):
    shader_path: str
    varname: str
    fallback: np.ndarray
    width: int

    def mean(self) -> np.ndarray:
        return self.fallback

    def corner_values(self, reader: _Reader, ctx: _MeshContext, sel: np.ndarray
                      ) -> tuple[np.ndarray, bool] | None:
        """([T, 3, n] per corner or [T, n] per face, is_per_corner) or None when absent."""
        return reader.primvar_values(ctx, self.varname, sel, self.width)

    def per_face(self, reader: _Reader, ctx: _MeshContext, sel: np.ndarray) -> np.ndarray | None:
        found = self.corner_values(reader, ctx, sel)
        if found is None:
            if self.varname != "displayColor" or not reader.ours:
                reader.warn(ctx.path, f"primvar {self.varname!r} read by {self.shader_path} is missing; "
                                      "used the reader's fallback")
            return None
        values, per_corner = found
        return values.mean(axis=1) if per_corner else values


@dataclass
class _Transform2d(_Source):
    inner: _Source
    scale: np.ndarray
    rotation_deg: float
    translation: np.ndarray

    def _apply(self, st: np.ndarray) -> np.ndarray:
        a = math.radians(self.rotation_deg)
        c, s = math.cos(a), math.sin(a)
        scaled = st * self.scale
        rot = np.stack([c * scaled[..., 0] - s * scaled[..., 1], s * scaled[..., 0] + c * scaled[..., 1]], -1)
        return rot + self.translation

    def mean(self) -> np.ndarray:
        return self._apply(self.inner.mean())

    def corner_values(self, reader: _Reader, ctx: _MeshContext, sel: np.ndarray):
        if isinstance(self.inner, (_PrimvarSource, _Transform2d)):
            found = self.inner.corner_values(reader, ctx, sel)
            if found is not None:
                return self._apply(found[0]), found[1]
        return None


@dataclass
class _TextureSource(_Source):
    shader_path: str
    image: np.ndarray | None     # decoded [H, W, 4] or None when it could not be loaded
    st: _Source
    scale: np.ndarray
    bias: np.ndarray
    fallback: np.ndarray         # [4] used when the image is missing
    wrap_s: str
    wrap_t: str
    channels: tuple[int, ...]

    def mean(self) -> np.ndarray:
        if self.image is None:
            return self.fallback[list(self.channels)]
        m = self.image.reshape(-1, 4).mean(axis=0) * self.scale + self.bias
        return m[list(self.channels)]

    def per_face(self, reader: _Reader, ctx: _MeshContext, sel: np.ndarray) -> np.ndarray | None:
        if self.image is None:
            return None
        found = None
        if isinstance(self.st, (_PrimvarSource, _Transform2d)):
            found = self.st.corner_values(reader, ctx, sel)
            if found is None:
                reader.warn(ctx.path, f"no texture coordinates for {self.shader_path}; "
                                      "sampled at the st reader's fallback")
        if found is None:
            uv = np.broadcast_to(np.asarray(self.st.mean(), np.float64)[:2], (len(sel), 2))
            samples = sample_bilinear(self.image, np.ascontiguousarray(uv), self.wrap_s, self.wrap_t)
            samples = samples.reshape(len(sel), 4)
        else:
            uv, per_corner = found
            if per_corner:
                pts = np.concatenate([uv, uv.mean(axis=1, keepdims=True)], axis=1)  # [T, 4, 2]
                flat = sample_bilinear(self.image, pts.reshape(-1, 2), self.wrap_s, self.wrap_t)
                samples = flat.reshape(len(sel), 4, 4).mean(axis=1)
            else:
                samples = sample_bilinear(self.image, uv.reshape(-1, 2), self.wrap_s, self.wrap_t)
        values = samples * self.scale + self.bias
        return values[:, list(self.channels)]


# --- the reader -----------------------------------------------------------------------------


@dataclass
class _Piece:
    """A mesh of a PointInstancer prototype, in its own frame, to be placed once per instance."""

    name: str    # base mesh name (made unique per instance)
    source: str  # the prototype mesh prim
    mesh: Mesh
    _flipped: np.ndarray | None = None

    def flipped_faces(self) -> np.ndarray:
        """The faces with the opposite winding (for mirroring instance transforms), computed once."""
        if self._flipped is None:
            self._flipped = np.ascontiguousarray(self.mesh.faces[:, [0, 2, 1]])
        return self._flipped


def _quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """[N, 3, 3] rotations of [N, 4] quaternions stored (i, j, k, real) as OpenUSD's arrays hold them; normalised
    first (half-precision ones rarely are); a zero quaternion is the identity."""
    length = np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(length > 0, q / np.where(length > 0, length, 1.0), np.array([0.0, 0.0, 0.0, 1.0]))
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


@dataclass
class _MaterialInfo:
    name: str                 # key in scene.materials
    diffuse: _Source


class _Reader:
    def __init__(self, stage: Usd.Stage, path: Path, subdivision_level: int = DEFAULT_SUBDIVISION_LEVEL) -> None:
        self.stage = stage
        self.path = path
        self.subdivision_level = subdivision_level
        self.refinements: dict[tuple, Refinement] = {}
        # PointInstancers: prototype paths (not read stand-alone), each prototype's meshes and lights, read once;
        # while a prototype is read, its meshes go to `capture` instead of the scene
        self.prototype_roots: set[str] = set()
        self.prototype_content: dict[str, list[tuple[np.ndarray, _Piece]]] = {}
        self.prototype_lights: dict[str, list[str]] = {}
        self.capture: list[_Piece] | None = None
        self.time = Usd.TimeCode.Default()
        self.xf_cache = UsdGeom.XformCache(self.time)
        self.xf_cache_early: UsdGeom.XformCache | None = None
        self._sampled_xform: dict[str, bool] = {}
        self.warnings: list[str] = []
        self._warned: set[str] = set()
        self.scene = Scene()
        self.ours = False
        self.materials: dict[str, _MaterialInfo] = {}
        self.images: dict[tuple[str, bool], np.ndarray | None] = {}
        self.mesh_names: set[str] = set()
        self.light_names: set[str] = set()
        self.camera_names: set[str] = set()
        self.stage_cameras: dict[str, dict] = {}  # per read camera: prim, clipping range (m), aperture aspect
        self.mesh_sources: dict[str, str] = {}
        self.default_material: str | None = None
        self.current_prim = "/"  # the prim being read, named in errors
        self._next_suffix: dict[int, dict[str, int]] = {}

    # -- warnings and names --

    def warn(self, prim_path: str, message: str) -> None:
        text = f"{prim_path}: {message}"
        if text in self._warned:
            return
        self._warned.add(text)
        self.warnings.append(text)
        warnings.warn(text, UsdReadWarning, stacklevel=4)

    def _warn_sublayer_metrics(self, up: str, mpu: float) -> None:
        """USD applies only the root layer's upAxis/metersPerUnit; say so when a used layer disagrees."""
        root_layer = self.stage.GetRootLayer()
        for layer in self.stage.GetUsedLayers():
            if layer == root_layer or layer.anonymous:
                continue
            meta = layer.pseudoRoot
            other_mpu = meta.GetInfo("metersPerUnit") if meta.HasInfo("metersPerUnit") else None
            other_up = meta.GetInfo("upAxis") if meta.HasInfo("upAxis") else None
            if other_mpu is not None and not np.isclose(float(other_mpu), mpu):
                self.warn("/", f"layer {layer.identifier} declares metersPerUnit {float(other_mpu):g} but the stage "
                               f"uses {mpu:g} (OpenUSD applies only the root layer's); its geometry is read in the "
                               "stage's units")
            if other_up is not None and other_up != up:
                self.warn("/", f"layer {layer.identifier} declares upAxis {other_up} but the stage uses {up} "
                               "(OpenUSD applies only the root layer's); its geometry is read in the stage's frame")

    def _unique(self, name: str, taken: set[str]) -> str:
        return unique_name(name, taken, self._next_suffix.setdefault(id(taken), {}))

    # -- stage level --

    def read(self) -> Scene:
        stage = self.stage
        layer_data = dict(stage.GetRootLayer().customLayerData)
        scene_json = layer_data.get(SCENE_KEY)
        self.ours = isinstance(scene_json, str)
        root = "/"
        for err in stage.GetCompositionErrors():
            site = re.search(r"<(/[^>]*)>\s*$", str(err.rootSite))
            self.warn(site.group(1) if site else root, f"composition error: {' '.join(str(err).split())}")

        up = UsdGeom.GetStageUpAxis(stage)
        if not stage.HasAuthoredMetadata("upAxis"):
            self.warn(root, f"upAxis is not authored; used the USD fallback {up!r}")
        mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
        if not stage.HasAuthoredMetadata("metersPerUnit"):
            self.warn(root, f"metersPerUnit is not authored; used the USD fallback {mpu} (centimetres)")
        if not mpu > 0:
            self.warn(root, f"metersPerUnit {mpu} is not positive; used 1")
            mpu = 1.0
        self._warn_sublayer_metrics(up, mpu)
        conv = np.eye(4)
        conv[:3, :3] = mpu * (_Y_TO_Z if up == UsdGeom.Tokens.y else np.eye(3))
        self.conversion = conv

        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        self.prototype_roots = self._point_instancer_prototypes(predicate)
        it = iter(Usd.PrimRange.Stage(stage, predicate))
        for prim in it:
            self.current_prim = str(prim.GetPath())
            if self.current_prim in self.prototype_roots:  # read through its PointInstancers
                it.PruneChildren()
                continue
            if self._skip_subtree(prim):
                it.PruneChildren()
                continue
            if prim.IsA(UsdGeom.Mesh):
                self._read_mesh(prim)
            elif prim.IsA(UsdGeom.PointInstancer):
                self._read_point_instancer(prim)  # its subtree (the prototypes, usually) is not read stand-alone
                it.PruneChildren()
            elif prim.IsA(UsdGeom.Gprim):
                self.warn(str(prim.GetPath()), f"{prim.GetTypeName()} is not supported (only UsdGeom.Mesh); skipped")
            elif prim.HasAPI(UsdLux.LightAPI):
                self._read_light(prim)
            elif prim.IsA(UsdLux.LightFilter):
                self.warn(str(prim.GetPath()), f"light filter {prim.GetTypeName()} is not supported; skipped")
            elif prim.IsA(UsdGeom.Camera) and not self.ours:
                self._read_camera(prim)

        self.current_prim = "/"
        if self.ours:
            self._restore_ours(scene_json)
        else:
            self.scene.metadata = {
                "source_file": str(self.path),
                "stage_cameras": dict(self.stage_cameras),
                "source_up_axis": str(up),
                "source_meters_per_unit": mpu,
                "mesh_prims": dict(self.mesh_sources),
            }
        if not self.scene.meshes:
            self.warn(root, "the stage has no readable UsdGeom.Mesh")
        self.scene.metadata["reader_warnings"] = list(self.warnings)
        return self.scene

    def _restore_ours(self, scene_json: str) -> None:
        try:
            data = json.loads(scene_json)
        except json.JSONDecodeError:
            self.warn("/", f"customLayerData {SCENE_KEY!r} is not valid JSON; rooms, openings and metadata lost")
            return
        scene = self.scene
        scene.rooms = [Room(**r) for r in data.get("rooms", [])]
        scene.openings = [Opening(kind=o["kind"], lo=tuple(o["lo"]), hi=tuple(o["hi"]),
                                  rooms=tuple(o["rooms"])) for o in data.get("openings", [])]
        solids: list[Any] = []
        for s in data.get("solids", []):
            s = dict(s)
            kind = s.pop("type")
            if kind == "box":
                solids.append(Box(center=tuple(s["center"]), half=tuple(s["half"]), yaw=s["yaw"]))
            elif kind == "cylinder":
                solids.append(Cylinder(center=tuple(s["center"]), radius=s["radius"],
                                       half_height=s["half_height"], inner_radius=s["inner_radius"]))
            elif kind == "ball":
                solids.append(Ball(center=tuple(s["center"]), radius=s["radius"]))
            else:
                self.warn("/", f"unknown solid type {kind!r} in {SCENE_KEY}; skipped")
        scene.solids = solids
        scene.cameras = [Camera(name=c["name"], position=tuple(c["position"]), target=tuple(c["target"]),
                                up=tuple(c["up"]), fov_deg=c["fov_deg"], room=c["room"])
                         for c in data.get("cameras", [])]
        meta = data.get("metadata", {})
        scene.metadata = dict(meta) if isinstance(meta, dict) else {"metadata": meta}

    def _skip_subtree(self, prim: Usd.Prim) -> bool:
        if not prim.IsA(UsdGeom.Imageable):
            return False
        img = UsdGeom.Imageable(prim)
        vis = img.GetVisibilityAttr()
        if vis.HasAuthoredValue() and vis.Get(self.time) == UsdGeom.Tokens.invisible:
            self.warn(str(prim.GetPath()), "invisible; skipped with its descendants")
            return True
        purpose = img.GetPurposeAttr()
        if purpose.HasAuthoredValue() and purpose.Get() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
            self.warn(str(prim.GetPath()), f"purpose {purpose.Get()!r}; skipped with its descendants "
                                           "(only default and render purpose are read)")
            return True
        return False

    # -- transforms --

    def _get(self, attr: Usd.Attribute, what: str, path: str) -> Any:
        value = attr.Get(self.time)
        if value is None and attr.GetNumTimeSamples() > 0:
            self.warn(path, f"{what} has only time samples; read its earliest sample")
            value = attr.Get(Usd.TimeCode.EarliestTime())
        return value

    def _has_sampled_only_xform(self, prim: Usd.Prim) -> bool:
        key = str(prim.GetPath())
        if key in self._sampled_xform:
            return self._sampled_xform[key]
        found = False
        if prim.IsA(UsdGeom.Xformable):
            for op in UsdGeom.Xformable(prim).GetOrderedXformOps():
                attr = op.GetAttr()
                if attr.GetNumTimeSamples() > 0 and attr.Get(self.time) is None:
                    found = True
                    break
        parent = prim.GetParent()
        if not found and parent and not parent.IsPseudoRoot():
            found = self._has_sampled_only_xform(parent)
        self._sampled_xform[key] = found
        return found

    def world(self, prim: Usd.Prim) -> np.ndarray:
        """[4, 4] column-vector local -> gi-bench world (stage up axis and units applied)."""
        if self._has_sampled_only_xform(prim):
            self.warn(str(prim.GetPath()), "transform has only time samples; read at the earliest sample")
            if self.xf_cache_early is None:
                self.xf_cache_early = UsdGeom.XformCache(Usd.TimeCode.EarliestTime())
            m = self.xf_cache_early.GetLocalToWorldTransform(prim)
        else:
            m = self.xf_cache.GetLocalToWorldTransform(prim)
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite xformOps: callers check and skip
            return self.conversion @ np.array(m, dtype=np.float64).T

    # -- primvars --

    def primvar_values(self, ctx: _MeshContext, name: str, sel: np.ndarray, width: int
                       ) -> tuple[np.ndarray, bool] | None:
        """Values of primvar ``name`` at the selected triangles.

        Returns ([T, 3, width] per corner, True) or ([T, width] per face, False); None when
        the mesh has no such primvar (or it cannot be used, with a warning).
        """
        pv = UsdGeom.PrimvarsAPI(ctx.prim).FindPrimvarWithInheritance(name)
        if not pv or not pv.HasValue():
            return None
        raw = pv.ComputeFlattened(self.time)
        if raw is None:
            return None
        values = np.asarray(raw, dtype=np.float64)
        values = values.reshape(len(values), -1) if values.ndim else values.reshape(1, 1)
        if pv.GetElementSize() != 1:
            self.warn(ctx.path, f"primvar {name!r} has elementSize {pv.GetElementSize()}; not supported, ignored")
            return None
        n = values.shape[1]
        if n == 0:
            return None
        if n < width:
            values = np.concatenate([values, np.repeat(values[:, -1:], width - n, axis=1)], axis=1)
        values = values[:, :width]
        interp = pv.GetInterpolation()
        expected = ctx.expected_count(interp)
        if expected is None or len(values) < expected:
            self.warn(ctx.path, f"primvar {name!r} has {len(values)} values for {interp} interpolation "
                                f"(needs {expected}); ignored")
            return None
        if ctx.refinement is not None and interp != UsdGeom.Tokens.constant:
            if interp == UsdGeom.Tokens.faceVarying and pv.IsIndexed():
                rule = UsdGeom.Mesh(ctx.prim).GetFaceVaryingLinearInterpolationAttr().Get()
                if rule != UsdGeom.Tokens.all:
                    self.warn(ctx.path, f"indexed faceVarying primvar {name!r} is interpolated linearly inside each "
                                        f"face of the subdivision surface (faceVaryingLinearInterpolation {rule!r} "
                                        "is not supported)")
            values = ctx.refinement.primvar(values[:expected], interp)
        if interp == UsdGeom.Tokens.constant:
            return np.broadcast_to(values[0], (len(sel), width)).copy(), False
        if interp == UsdGeom.Tokens.uniform:
            return values[ctx.tri_poly[sel]], False
        corners = ctx.corners[sel]
        if interp == UsdGeom.Tokens.faceVarying:
            return values[corners], True
        return values[ctx.fvi[corners]], True

    # -- meshes --

    def _read_mesh(self, prim: Usd.Prim, xf: np.ndarray | None = None) -> None:
        """Read one UsdGeom.Mesh into ``xf``'s frame (default: its world transform; a PointInstancer
        prototype's meshes are read relative to the prototype's root)."""
        path = str(prim.GetPath())
        mesh = UsdGeom.Mesh(prim)
        points = self._get(mesh.GetPointsAttr(), "points", path)
        counts = self._get(mesh.GetFaceVertexCountsAttr(), "faceVertexCounts", path)
        fvi = self._get(mesh.GetFaceVertexIndicesAttr(), "faceVertexIndices", path)
        if points is None or counts is None or fvi is None or len(points) == 0 or len(counts) == 0:
            self.warn(path, "mesh has no points or faces; skipped")
            return
        points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        counts = np.asarray(counts, dtype=np.int64)
        fvi = np.asarray(fvi, dtype=np.int64)
        if int(counts.sum()) != len(fvi) or (counts < 0).any():
            self.warn(path, f"faceVertexCounts sum to {int(counts.sum())} but there are {len(fvi)} "
                            "faceVertexIndices; skipped")
            return
        if len(fvi) and (fvi.min() < 0 or fvi.max() >= len(points)):
            self.warn(path, f"faceVertexIndices out of range for {len(points)} points; skipped")
            return
        if prim.HasAPI(UsdLux.MeshLightAPI):
            self.warn(path, "MeshLightAPI emission is not supported; read the geometry only")

        keep = counts >= 3
        if (~keep).any():
            self.warn(path, f"{int((~keep).sum())} faces with fewer than 3 vertices dropped")
        finite = np.isfinite(points).all(axis=1)
        if not finite.all():
            bad_corner = ~finite[fvi]
            poly_of_corner = np.repeat(np.arange(len(counts)), counts)
            bad_poly = np.bincount(poly_of_corner, weights=bad_corner, minlength=len(counts)) > 0
            keep &= ~bad_poly
            self.warn(path, f"{int((~finite).sum())} points are not finite; {int(bad_poly.sum())} faces "
                            "using them dropped")
        valid = keep.copy()  # a subdivision surface is refined over these faces, holes cut out afterwards
        holes = mesh.GetHoleIndicesAttr().Get(self.time)
        if holes is not None and len(holes):
            holes = np.asarray(holes, np.int64)
            holes = holes[(holes >= 0) & (holes < len(counts))]
            keep[holes] = False
            self.warn(path, f"{len(holes)} hole faces (holeIndices) dropped")
        cage_faces = len(counts)
        refinement = self._refinement(mesh, path, counts, fvi, len(points), valid)
        if refinement is not None:  # the refined mesh replaces the cage; each face shares its cage face's fate
            points = refinement.points(points)
            keep = keep[refinement.parent]
            counts, fvi = refinement.counts, refinement.fvi
        corners, tri_poly = fan_triangulate(counts, keep)
        if len(corners) == 0:
            self.warn(path, "mesh has no triangles after dropping invalid faces; skipped")
            return

        xf = self.world(prim) if xf is None else xf
        if not np.isfinite(xf).all():
            self.warn(path, "world transform is not finite (NaN or infinite xformOp values); skipped")
            return
        a3 = xf[:3, :3]
        identity = np.array_equal(xf, np.eye(4))
        det = float(np.linalg.det(a3))
        if det == 0.0:
            self.warn(path, "world transform is singular; skipped")
            return
        left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
        if left != (det < 0):
            corners = corners[:, [0, 2, 1]]
        with np.errstate(over="ignore", invalid="ignore"):
            world_points = points if identity else (points.astype(np.float64) @ a3.T + xf[:3, 3]).astype(np.float32)
        if not np.isfinite(world_points[fvi[corners]]).all():
            self.warn(path, "points overflow float32 in metres after the transform and metersPerUnit; skipped")
            return

        ctx = _MeshContext(prim=prim, path=path, counts=counts, fvi=fvi, corners=corners,
                           tri_poly=tri_poly, num_points=len(points), refinement=refinement)
        if refinement is None:
            normals, interp = self._mesh_normals(mesh, ctx)
        else:  # a subdivision surface defines its own normals (the USD spec: authored ones are not used)
            normals = vertex_normals(points, counts[keep], fvi[np.repeat(keep, counts)])
            normals = -normals if left else normals  # the front of a leftHanded mesh winds clockwise
            interp = UsdGeom.Tokens.vertex
        normal_xf = None if identity else np.linalg.inv(a3).T

        def xform_normals(n: np.ndarray) -> np.ndarray:
            n = np.asarray(n, np.float64)
            if normal_xf is not None:
                n = n @ normal_xf.T
            length = np.linalg.norm(n, axis=1)
            if normal_xf is None and np.all(np.abs(length - 1.0) < 1e-6):
                return np.asarray(n, np.float32)
            return _normalize(n).astype(np.float32)

        if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
            verts, faces = world_points, fvi[corners]
            vnormals = xform_normals(normals)
            unwelded = False
        elif interp == UsdGeom.Tokens.constant:
            verts, faces = world_points, fvi[corners]
            vnormals = np.broadcast_to(xform_normals(normals[:1]), verts.shape).copy()
            unwelded = False
        elif interp in (UsdGeom.Tokens.faceVarying, UsdGeom.Tokens.uniform):
            verts, faces = world_points[fvi], corners
            if interp == UsdGeom.Tokens.uniform:
                normals = normals[np.repeat(np.arange(len(counts)), counts)]
            vnormals = xform_normals(normals)
            unwelded = True
        else:  # flat: one vertex per polygon corner, normal of the polygon's winding
            verts, faces = world_points[fvi], corners
            raw = _face_normals_raw(verts, faces)
            poly_n = np.stack([np.bincount(tri_poly, weights=raw[:, c], minlength=len(counts))
                               for c in range(3)], axis=1)
            vnormals = _normalize(poly_n)[np.repeat(np.arange(len(counts)), counts)].astype(np.float32)
            unwelded = True

        groups = self._material_groups(prim, path, cage_faces)
        tri_group = groups[0][tri_poly if refinement is None else refinement.parent[tri_poly]]  # subsets: cage faces
        codes = np.unique(tri_group)
        dropped = bool((~keep).any())
        base_name = self._ours_str(prim, "gibench:name") or prim.GetName()
        for code in codes:
            sel = np.nonzero(tri_group == code)[0] if len(codes) > 1 else np.arange(len(faces))
            material = groups[1][int(code)]
            sub_faces = faces[sel]
            if len(codes) > 1 or dropped or unwelded:
                used, inverse = np.unique(sub_faces.reshape(-1), return_inverse=True)
                if len(used) == len(verts):
                    sub_verts, sub_normals = verts, vnormals
                else:
                    sub_verts, sub_normals = verts[used], vnormals[used]
                    sub_faces = inverse.reshape(-1, 3)
            else:
                sub_verts, sub_normals = verts, vnormals
            suffix = ""
            if len(codes) > 1:
                suffix = "_" + (groups[2][int(code)] or "unassigned")
            self._emit_mesh(prim, path, base_name + suffix, ctx, sel, sub_verts, sub_faces, sub_normals,
                            material)

    def _emit_mesh(self, prim: Usd.Prim, path: str, name: str, ctx: _MeshContext, sel: np.ndarray,
                   verts: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                   material: UsdShade.Material | None) -> None:
        face_albedo = None
        if material is not None:
            info = self._material(material)
            mat_name = info.name
            per_face = info.diffuse.per_face(self, ctx, sel)
            if per_face is not None:
                face_albedo = self._clip(per_face, 0.0, 1.0, path, "per-face albedo")
        else:
            mat_name = self._default_material()
            found = self.primvar_values(ctx, "displayColor", sel, 3)
            if found is None:
                self.warn(path, "no bound material and no displayColor; used grey albedo 0.5")
            else:
                values, per_corner = found
                face_albedo = self._clip(values.mean(axis=1) if per_corner else values, 0.0, 1.0, path,
                                         "displayColor albedo")
        exposed = None
        category, room = "object", -1
        if self.ours:
            category = self._ours_str(prim, "gibench:category") or "object"
            room_attr = prim.GetAttribute("gibench:room")
            room = int(room_attr.Get()) if room_attr and room_attr.HasValue() else -1
            pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("gibench:exposed")
            if pv and pv.HasValue():
                mask = np.asarray(pv.Get(), bool)
                if len(mask) == len(ctx.counts):
                    exposed = mask[ctx.tri_poly[sel]]
        verts, faces, normals, flipped, unwelded = make_normals_agree(verts, faces, normals)
        if flipped or unwelded:
            self.warn(path, f"normals disagreed with the face winding: {flipped} vertex normals flipped, "
                            f"{unwelded} faces given flat normals")
        if self.capture is not None:  # a PointInstancer prototype's mesh: named and placed per instance
            self.capture.append(_Piece(name=name, source=path, mesh=Mesh(
                name=name, vertices=verts, faces=faces, normals=normals, material=mat_name, face_albedo=face_albedo,
                exposed=exposed, category=category, room=room)))
            return
        unique = self._unique(name, self.mesh_names)
        self.mesh_sources[unique] = path
        self.scene.meshes.append(Mesh(name=unique, vertices=verts, faces=faces, normals=normals,
                                      material=mat_name, face_albedo=face_albedo, exposed=exposed,
                                      category=category, room=room))

    def _mesh_normals(self, mesh: UsdGeom.Mesh, ctx: _MeshContext) -> tuple[np.ndarray | None, str | None]:
        pv = UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar("normals")
        if pv and pv.HasAuthoredValue():
            values = pv.ComputeFlattened(self.time)
            interp = pv.GetInterpolation()
        else:
            attr = mesh.GetNormalsAttr()
            if not attr.HasAuthoredValue():
                return None, None
            values = self._get(attr, "normals", ctx.path)
            interp = mesh.GetNormalsInterpolation()
        if values is None or len(values) == 0:
            return None, None
        values = np.asarray(values, np.float32).reshape(-1, 3)
        if not np.isfinite(values).all():
            self.warn(ctx.path, "normals are not finite; computed flat normals instead")
            return None, None
        expected = ctx.expected_count(interp)
        if expected is None or len(values) < expected:
            self.warn(ctx.path, f"{len(values)} normals for {interp} interpolation (needs {expected}); "
                                "computed flat normals instead")
            return None, None
        return values[:expected], interp

    def _ours_str(self, prim: Usd.Prim, name: str) -> str | None:
        if not self.ours:
            return None
        attr = prim.GetAttribute(name)
        if attr and attr.HasValue():
            return str(attr.Get())
        return None

    def _clip(self, values: np.ndarray, lo: float, hi: float | None, path: str, what: str) -> np.ndarray:
        values = np.asarray(values, np.float64)
        if not np.isfinite(values).all():
            self.warn(path, f"{what} has non-finite values; set to {lo}")
            values = np.where(np.isfinite(values), values, lo)
        clipped = np.clip(values, lo, hi)
        if np.any(np.abs(clipped - values) > 1e-6):
            bound = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
            self.warn(path, f"{what} outside {bound}; clipped")
        return clipped.astype(np.float32)

    # -- subdivision surfaces --

    def _refinement(self, mesh: UsdGeom.Mesh, path: str, counts: np.ndarray, fvi: np.ndarray, num_points: int,
                    valid: np.ndarray) -> Refinement | None:
        """The refinement of a subdivision surface at the reader's level; None to read the polygons as they are."""
        scheme = str(mesh.GetSubdivisionSchemeAttr().Get())
        if scheme == UsdGeom.Tokens.none:
            return None
        if not mesh.GetSubdivisionSchemeAttr().HasAuthoredValue() and self.subdivision_level > 0:
            # many exporters never author it, so say so: the mesh may be meant as polygons
            self.warn(path, "subdivisionScheme is not authored: refined as catmullClark, the USD fallback "
                            "(author 'none' for a polygonal mesh, or pass --subdivision-level 0)")
        if scheme not in SCHEMES:
            self.warn(path, f"subdivisionScheme {scheme!r} is not supported ({', '.join(SCHEMES)} are); read the "
                            "control cage")
            return None
        if self.subdivision_level == 0:
            return None
        boundary = str(mesh.GetInterpolateBoundaryAttr().Get(self.time))
        if boundary not in BOUNDARY_RULES:
            self.warn(path, f"interpolateBoundary {boundary!r} is not supported ({', '.join(BOUNDARY_RULES)} are); "
                            "refined with edgeAndCorner")
            boundary = "edgeAndCorner"
        if scheme == "catmullClark" and mesh.GetTriangleSubdivisionRuleAttr().Get(self.time) == "smooth":
            self.warn(path, "triangleSubdivisionRule 'smooth' is not supported; triangles refined with the "
                            "catmullClark rule")
        if scheme == "loop" and np.any(counts[valid] != 3):
            self.warn(path, f"{int((counts[valid] != 3).sum())} faces of a loop mesh are not triangles; "
                            "fan-triangulated before refining")
        degenerate = degenerate_faces(counts, fvi) & valid
        if degenerate.any():
            self.warn(path, f"{int(degenerate.sum())} faces repeat a vertex at consecutive corners; left out of "
                            "the subdivision surface")
        creases = self._creases(mesh, path, num_points)
        corners = self._corners(mesh, path, num_points)
        digest = hashlib.blake2b(digest_size=16)
        for part in (counts, fvi, valid, *(creases or ()), *(corners or ())):
            digest.update(np.ascontiguousarray(part).tobytes())
            digest.update(b"|")
        key = (scheme, boundary, self.subdivision_level, num_points, digest.hexdigest())
        if key not in self.refinements:  # instances and copies share one topology
            self.refinements[key] = refine(counts, fvi, num_points, scheme, self.subdivision_level,
                                           face_mask=valid, boundary=boundary, creases=creases, corners=corners)
        return self.refinements[key]

    def _creases(self, mesh: UsdGeom.Mesh, path: str, num_points: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Authored creases as (edges [K, 2], sharpness [K]); None when there are none or they are malformed."""
        indices = mesh.GetCreaseIndicesAttr().Get(self.time)
        if indices is None or len(indices) == 0:
            return None
        indices = np.asarray(indices, np.int64)
        lengths = np.asarray(mesh.GetCreaseLengthsAttr().Get(self.time) or [], np.int64)
        sharpness = np.asarray(mesh.GetCreaseSharpnessesAttr().Get(self.time) or [], np.float64)
        n_edges = int(np.maximum(lengths - 1, 0).sum())
        if (lengths < 2).any() or int(lengths.sum()) != len(indices) or len(sharpness) not in (len(lengths), n_edges):
            self.warn(path, f"creases malformed ({len(indices)} creaseIndices, creaseLengths summing to "
                            f"{int(lengths.sum())}, {len(sharpness)} creaseSharpnesses); creases ignored")
            return None
        if (indices < 0).any() or (indices >= num_points).any():
            self.warn(path, "creaseIndices out of range; creases ignored")
            return None
        starts = np.cumsum(lengths) - lengths
        # edge j of crease i joins indices[starts[i] + j] and the next one
        crease = np.repeat(np.arange(len(lengths)), lengths - 1)
        first = starts[crease] + (np.arange(n_edges) - np.repeat(np.cumsum(lengths - 1) - (lengths - 1), lengths - 1))
        edges = np.stack([indices[first], indices[first + 1]], axis=1)
        sharp = sharpness[crease] if len(sharpness) == len(lengths) and len(lengths) != n_edges else sharpness
        return edges, sharp

    def _corners(self, mesh: UsdGeom.Mesh, path: str, num_points: int) -> tuple[np.ndarray, np.ndarray] | None:
        indices = mesh.GetCornerIndicesAttr().Get(self.time)
        if indices is None or len(indices) == 0:
            return None
        indices = np.asarray(indices, np.int64)
        sharpness = np.asarray(mesh.GetCornerSharpnessesAttr().Get(self.time) or [], np.float64)
        if len(sharpness) != len(indices) or (indices < 0).any() or (indices >= num_points).any():
            self.warn(path, f"corners malformed ({len(indices)} cornerIndices, {len(sharpness)} cornerSharpnesses, "
                            f"for {num_points} points); corners ignored")
            return None
        return indices, sharpness

    # -- point instancers --

    def _point_instancer_prototypes(self, predicate: Any) -> set[str]:
        """Paths of every PointInstancer's prototypes: they are read through their instancers only."""
        found: set[str] = set()
        for prim in Usd.PrimRange.Stage(self.stage, predicate):
            if prim.IsA(UsdGeom.PointInstancer):
                found.update(str(p) for p in UsdGeom.PointInstancer(prim).GetPrototypesRel().GetForwardedTargets())
        return found

    def _read_point_instancer(self, prim: Usd.Prim) -> None:
        path = str(prim.GetPath())
        world = self.world(prim)
        if not np.isfinite(world).all():
            self.warn(path, "world transform is not finite; PointInstancer skipped")
            return
        content = self._instancer_content(prim, frozenset())
        self.current_prim = path
        for xf, piece in content:
            self._emit_instance(piece, world @ xf)

    def _instancer_content(self, prim: Usd.Prim, stack: frozenset[str]) -> list[tuple[np.ndarray, _Piece]]:
        """Every (transform into the instancer's frame, prototype mesh) of a PointInstancer, instance by instance."""
        path = str(prim.GetPath())
        xforms, proto_index, prototypes = self._instance_transforms(prim, path)
        contents: dict[int, list[tuple[np.ndarray, _Piece]]] = {}
        for p, proto in enumerate(prototypes):
            if proto is None or not np.any(proto_index == p):
                continue
            contents[p] = self._prototype_content(proto, path, stack)
            lights = self.prototype_lights.get(str(proto.GetPath()))
            if lights:
                self.warn(path, f"prototype {proto.GetPath()} holds {len(lights)} light(s) ({lights[0]}"
                                f"{', ...' if len(lights) > 1 else ''}); lights in PointInstancer prototypes are "
                                "not read")
        out: list[tuple[np.ndarray, _Piece]] = []
        for xf, p in zip(xforms, proto_index, strict=True):
            out.extend((xf @ m, piece) for m, piece in contents.get(int(p), ()))
        return out

    def _instance_transforms(self, prim: Usd.Prim, path: str
                             ) -> tuple[np.ndarray, np.ndarray, list[Usd.Prim | None]]:
        """([N, 4, 4] column-vector transforms into the instancer's frame, [N] prototype index, prototypes)
        of the instances that are shown (invisibleIds and inactive ids left out)."""
        inst = UsdGeom.PointInstancer(prim)
        empty = (np.zeros((0, 4, 4)), np.zeros(0, np.int64), [])
        prototypes: list[Usd.Prim | None] = []
        for target in inst.GetPrototypesRel().GetForwardedTargets():
            proto = self.stage.GetPrimAtPath(target)
            if not proto or not proto.IsValid():
                self.warn(path, f"prototype {target} does not exist; its instances skipped")
                proto = None
            prototypes.append(proto)
        indices = self._get(inst.GetProtoIndicesAttr(), "protoIndices", path)
        if indices is None or len(indices) == 0:
            self.warn(path, "PointInstancer has no protoIndices; nothing instanced")
            return empty
        index = np.asarray(indices, np.int64)
        n = len(index)
        positions = self._get(inst.GetPositionsAttr(), "positions", path)
        if positions is None or len(positions) != n:
            self.warn(path, f"{0 if positions is None else len(positions)} positions for {n} protoIndices; "
                            "PointInstancer skipped")
            return empty
        shown = np.ones(n, bool)
        bad = (index < 0) | (index >= len(prototypes))
        if bad.any():
            self.warn(path, f"{int(bad.sum())} protoIndices outside the {len(prototypes)} prototypes; those "
                            "instances skipped")
            shown &= ~bad
        ids = self._get(inst.GetIdsAttr(), "ids", path)
        if ids is not None and len(ids) != n:
            self.warn(path, f"{len(ids)} ids for {n} instances; invisibleIds and inactive ids ignored")
        else:
            hidden = inst.GetInvisibleIdsAttr()
            time = (Usd.TimeCode.EarliestTime() if hidden.Get(self.time) is None and hidden.GetNumTimeSamples()
                    else self.time)
            if time != self.time:
                self.warn(path, "invisibleIds has only time samples; read its earliest sample")
            mask = np.asarray(inst.ComputeMaskAtTime(time), bool)
            if len(mask) == n:
                shown &= mask
        pos = np.asarray(positions, np.float64).reshape(n, 3)
        rot = np.broadcast_to(np.eye(3), (n, 3, 3))
        quats = None
        full = inst.GetOrientationsfAttr() if hasattr(inst, "GetOrientationsfAttr") else None  # newer OpenUSD only
        for attr, what in ((full, "orientationsf"), (inst.GetOrientationsAttr(), "orientations")):
            if attr and attr.HasValue():  # orientationsf wins over the half-precision orientations
                quats = self._get(attr, what, path)
                if quats is not None and len(quats) != n:
                    self.warn(path, f"{len(quats)} {what} for {n} instances; ignored")
                    quats = None
                break
        if quats is not None and len(quats):
            rot = _quaternion_matrices(np.asarray(quats, np.float64).reshape(n, 4))
        scales = self._get(inst.GetScalesAttr(), "scales", path) if inst.GetScalesAttr().HasValue() else None
        if scales is not None and len(scales) != n:
            self.warn(path, f"{len(scales)} scales for {n} instances; ignored")
            scales = None
        linear = rot if scales is None else rot * np.asarray(scales, np.float64).reshape(n, 1, 3)
        xforms = np.zeros((n, 4, 4))
        xforms[:, :3, :3] = linear
        xforms[:, :3, 3] = pos
        xforms[:, 3, 3] = 1.0
        # each prototype root's own transform is the most local part (UsdGeom's IncludeProtoXform)
        proto_xf = [np.eye(4) if proto is None else self._local(proto) for proto in prototypes]
        for p, local in enumerate(proto_xf):
            sel = shown & (index == p)
            if sel.any() and not np.array_equal(local, np.eye(4)):
                xforms[sel] = xforms[sel] @ local
        finite = np.isfinite(xforms).all(axis=(1, 2))
        if not finite[shown].all():
            self.warn(path, f"{int((~finite & shown).sum())} instance transforms are not finite; skipped")
            shown &= finite
        keep = np.nonzero(shown)[0]
        return xforms[keep], index[keep], prototypes

    def _local(self, prim: Usd.Prim) -> np.ndarray:
        """[4, 4] column-vector local transform of a prim (its own xformOps)."""
        cache = self.xf_cache
        if self._has_sampled_only_xform(prim):
            if self.xf_cache_early is None:
                self.xf_cache_early = UsdGeom.XformCache(Usd.TimeCode.EarliestTime())
            cache = self.xf_cache_early
        m, _ = cache.GetLocalTransformation(prim)
        return np.array(m, dtype=np.float64).T

    def _relative(self, prim: Usd.Prim, root: Usd.Prim) -> np.ndarray:
        """[4, 4] column-vector transform from a prim's frame to its ancestor ``root``'s (root's own ops excluded)."""
        if prim == root:
            return np.eye(4)
        cache = self.xf_cache
        if self._has_sampled_only_xform(prim):
            self.warn(str(prim.GetPath()), "transform has only time samples; read at the earliest sample")
            if self.xf_cache_early is None:
                self.xf_cache_early = UsdGeom.XformCache(Usd.TimeCode.EarliestTime())
            cache = self.xf_cache_early
        m, _ = cache.ComputeRelativeTransform(prim, root)
        return np.array(m, dtype=np.float64).T

    def _prototype_content(self, root: Usd.Prim, instancer: str, stack: frozenset[str]
                           ) -> list[tuple[np.ndarray, _Piece]]:
        """The meshes of a prototype subtree as (transform into the root's frame, mesh in its own frame); nested
        PointInstancers expanded. Read once per prototype and reused for each of its instances."""
        key = str(root.GetPath())
        if key in self.prototype_content:
            return self.prototype_content[key]
        if key in stack:
            self.warn(instancer, f"prototype {key} instances itself (a cycle of PointInstancers); skipped")
            return []
        stack = stack | {key}
        content: list[tuple[np.ndarray, _Piece]] = []
        lights: list[str] = []
        captured: list[_Piece] = []
        outer, self.capture = self.capture, captured
        try:
            it = iter(Usd.PrimRange(root, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))
            for prim in it:
                ppath = str(prim.GetPath())
                self.current_prim = ppath
                if self._skip_subtree(prim):
                    it.PruneChildren()
                    continue
                if prim.IsA(UsdGeom.Mesh):
                    before = len(captured)
                    rel = self._relative(prim, root)
                    self._read_mesh(prim, xf=rel)
                    content.extend((np.eye(4), piece) for piece in captured[before:])
                elif prim.IsA(UsdGeom.PointInstancer):
                    rel = self._relative(prim, root)
                    content.extend((rel @ m, piece) for m, piece in self._instancer_content(prim, stack))
                    it.PruneChildren()
                elif prim.IsA(UsdGeom.Gprim):
                    self.warn(ppath, f"{prim.GetTypeName()} is not supported (only UsdGeom.Mesh); skipped")
                elif prim.HasAPI(UsdLux.LightAPI):
                    lights.append(ppath)
        finally:
            self.capture = outer
        self.prototype_content[key] = content
        self.prototype_lights[key] = lights
        return content

    def _emit_instance(self, piece: _Piece, xf: np.ndarray) -> None:
        """One instance of a prototype mesh: its mesh through ``xf`` (the instance's world transform)."""
        a3 = xf[:3, :3]
        det = float(np.linalg.det(a3))
        if not np.isfinite(xf).all() or det == 0.0:
            self.warn(piece.source, "an instance's transform is singular or not finite; that instance skipped")
            return
        mesh = piece.mesh
        verts = (mesh.vertices.astype(np.float64) @ a3.T + xf[:3, 3]).astype(np.float32)
        if not np.isfinite(verts).all():
            self.warn(piece.source, "points of an instance overflow float32 in metres; that instance skipped")
            return
        normals = _normalize(mesh.normals.astype(np.float64) @ np.linalg.inv(a3)).astype(np.float32)
        faces = mesh.faces if det > 0 else piece.flipped_faces()
        gram = a3.T @ a3
        if not np.allclose(gram, np.eye(3) * gram[0, 0], rtol=0, atol=1e-9 * abs(gram[0, 0])):
            # a non-uniform scale or shear can tilt a normal past its face's winding: the scene.py rule again
            verts, faces, normals, flipped, unwelded = make_normals_agree(verts, faces, normals)
            if flipped or unwelded:
                self.warn(piece.source, f"normals of an instance disagreed with the face winding: {flipped} vertex "
                                        f"normals flipped, {unwelded} faces given flat normals")
        unique = self._unique(piece.name, self.mesh_names)
        self.mesh_sources[unique] = piece.source
        self.scene.meshes.append(Mesh(name=unique, vertices=verts, faces=faces, normals=normals,
                                      material=mesh.material, face_albedo=mesh.face_albedo, exposed=mesh.exposed,
                                      category=mesh.category, room=mesh.room))

    # -- materials --

    def _material_groups(self, prim: Usd.Prim, path: str, num_faces: int
                         ) -> tuple[np.ndarray, list[UsdShade.Material | None], list[str]]:
        """Per-polygon group code, the material of each code, and each code's subset name."""
        api = UsdShade.MaterialBindingAPI(prim)
        bound, _ = api.ComputeBoundMaterial(UsdShade.Tokens.full)  # falls back to all-purpose
        materials: list[UsdShade.Material | None] = [bound if bound else None]
        names = [""]
        codes = np.zeros(num_faces, np.int64)
        assigned = np.zeros(num_faces, bool)
        by_path: dict[str, int] = {str(bound.GetPath()) if bound else "": 0}
        for subset in api.GetMaterialBindSubsets():
            spath = str(subset.GetPrim().GetPath())
            if subset.GetElementTypeAttr().Get() != UsdGeom.Tokens.face:
                self.warn(spath, "GeomSubset element type is not 'face'; ignored")
                continue
            mat, _ = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial(UsdShade.Tokens.full)
            idx = np.asarray(subset.GetIndicesAttr().Get(self.time) or [], np.int64)
            bad = (idx < 0) | (idx >= num_faces)
            if bad.any():
                self.warn(spath, f"{int(bad.sum())} subset indices out of range; ignored")
                idx = idx[~bad]
            if assigned[idx].any():
                self.warn(spath, f"{int(assigned[idx].sum())} faces already in another materialBind subset; "
                                 "this subset's material wins")
            assigned[idx] = True
            key = str(mat.GetPath()) if mat else ""
            if key not in by_path:
                by_path[key] = len(materials)
                materials.append(mat if mat else None)
                names.append(subset.GetPrim().GetName())
            codes[idx] = by_path[key]
        return codes, materials, names

    def _default_material(self) -> str:
        if self.default_material is None:
            name = unique_name("default", set(self.scene.materials), {})
            self.scene.materials[name] = Material(name=name, albedo=DEFAULT_ALBEDO)
            self.default_material = name
        return self.default_material

    def _add_material(self, base: str, material: Material) -> str:
        """Add under a unique name; merge with an identical material of the same base name."""
        values = (material.albedo, material.emission, material.roughness, material.metallic)
        candidate, k = base, 1
        while candidate in self.scene.materials:
            other = self.scene.materials[candidate]
            if (other.albedo, other.emission, other.roughness, other.metallic) == values and not self.ours:
                return candidate
            candidate = f"{base}_{k}"
            k += 1
        material.name = candidate if not self.ours else material.name
        self.scene.materials[candidate] = material
        return candidate

    def _material(self, material: UsdShade.Material) -> _MaterialInfo:
        key = str(material.GetPath())
        if key in self.materials:
            return self.materials[key]
        prim = material.GetPrim()
        surface, _, _ = material.ComputeSurfaceSource()
        shader_id = surface.GetShaderId() if surface else None
        albedo_src: _Source = _Const(np.array(DEFAULT_ALBEDO))
        emission = (0.0, 0.0, 0.0)
        roughness: float | None = None
        metallic: float | None = None
        if not surface:
            self.warn(key, "material has no universal surface output (UsdPreviewSurface); used grey albedo 0.5")
        elif shader_id != "UsdPreviewSurface":
            self.warn(key, f"surface shader {surface.GetPath()} is {shader_id!r}, not UsdPreviewSurface; "
                           "used grey albedo 0.5")
        else:
            spath = str(surface.GetPath())
            albedo_src = self._input_source(surface, "diffuseColor", _PS_DIFFUSE, 3, key,
                                            missing=DEFAULT_ALBEDO)
            emission_src = self._input_source(surface, "emissiveColor", (0.0, 0.0, 0.0), 3, key,
                                              missing=(0.0, 0.0, 0.0))
            if not isinstance(emission_src, _Const):
                self.warn(key, "spatially varying emissiveColor reduced to its mean")
            emission = tuple(_f32(x) for x in self._clip(emission_src.mean(), 0.0, None, key, "emissiveColor"))
            spec_wf = self._const_input(surface, "useSpecularWorkflow", 0, key)
            spec_color = self._const_input(surface, "specularColor", (0.0, 0.0, 0.0), key)
            rough_authored = self._is_authored(surface, "roughness")
            metal_authored = self._is_authored(surface, "metallic")
            rough = _f32(self._float_input(surface, "roughness", _PS_ROUGHNESS, key))
            metal = _f32(self._float_input(surface, "metallic", _PS_METALLIC, key))
            if int(spec_wf) == 1:
                if max(spec_color) <= 0.0:
                    roughness, metallic = None, None  # the Lambertian pattern
                else:
                    self.warn(key, "specular workflow with a non-black specularColor approximated as a "
                                   f"dielectric of roughness {rough:g}")
                    roughness, metallic = rough, None
            elif self.ours:
                roughness = rough if rough_authored else None
                metallic = metal if metal_authored else None
            else:
                roughness, metallic = rough, metal
            if roughness is not None:
                roughness = float(min(max(roughness, 0.0), 1.0))
            if metallic is not None:
                metallic = float(min(max(metallic, 0.0), 1.0))
            self._warn_ignored_inputs(surface, spath)
        albedo = tuple(_f32(x) for x in self._clip(np.asarray(albedo_src.mean(), np.float64), 0.0, 1.0,
                                                    key, "diffuseColor"))
        base = self._ours_str(prim, "gibench:key") or prim.GetName()
        mat = Material(name=self._ours_str(prim, "gibench:name") or base, albedo=albedo, emission=emission,
                       roughness=roughness, metallic=metallic)
        name = self._add_material(base, mat)
        info = _MaterialInfo(name=name, diffuse=albedo_src)
        self.materials[key] = info
        return info

    def _warn_ignored_inputs(self, surface: UsdShade.Shader, spath: str) -> None:
        opacity = surface.GetInput("opacity")
        if opacity and (opacity.HasConnectedSource() or
                        (opacity.GetAttr().HasAuthoredValue() and float(opacity.Get()) < 1.0)):
            self.warn(spath, "opacity below 1 is not supported; treated as opaque")
        for name, what in (("normal", "normal map"), ("displacement", "displacement"),
                           ("clearcoat", "clearcoat")):
            inp = surface.GetInput(name)
            if not inp:
                continue
            if inp.HasConnectedSource() or (name == "clearcoat" and inp.GetAttr().HasAuthoredValue()
                                            and float(inp.Get()) > 0.0):
                self.warn(spath, f"{what} is not supported; ignored")

    @staticmethod
    def _is_authored(shader: UsdShade.Shader, name: str) -> bool:
        inp = shader.GetInput(name)
        return bool(inp) and bool(inp.GetValueProducingAttributes(False))

    def _const_input(self, shader: UsdShade.Shader, name: str, default: Any, where: str) -> Any:
        inp = shader.GetInput(name)
        if not inp:
            return default
        attrs = inp.GetValueProducingAttributes(False)
        if not attrs:
            return default
        attr = attrs[0]
        if UsdShade.Utils.GetType(attr.GetName()) == UsdShade.AttributeType.Output:
            self.warn(where, f"{shader.GetPath()}.inputs:{name} is connected to a shader; not supported, "
                             "used its default")
            return default
        value = attr.Get(self.time)
        if value is None:
            return default
        return tuple(value) if isinstance(value, (Gf.Vec3f, Gf.Vec3d)) else value

    def _float_input(self, shader: UsdShade.Shader, name: str, default: float, where: str) -> float:
        src = self._input_source(shader, name, (default,), 1, where, missing=(default,))
        if not isinstance(src, _Const):
            self.warn(where, f"spatially varying {name} reduced to its mean")
        return float(np.asarray(src.mean()).reshape(-1)[0])

    def _input_source(self, shader: UsdShade.Shader, name: str, default: tuple, width: int, where: str,
                      missing: tuple) -> _Source:
        """The source of a shader input: a constant, a primvar reader or a texture."""
        inp = shader.GetInput(name)
        if not inp:
            return _Const(np.asarray(default, np.float64))
        attrs = inp.GetValueProducingAttributes(False)
        if not attrs:
            return _Const(np.asarray(default, np.float64))
        attr = attrs[0]
        if UsdShade.Utils.GetType(attr.GetName()) != UsdShade.AttributeType.Output:
            value = attr.Get(self.time)
            if value is None:
                return _Const(np.asarray(default, np.float64))
            arr = np.asarray(value, np.float64).reshape(-1)
            if len(arr) < width:
                arr = np.repeat(arr[:1], width)
            return _Const(arr[:width])
        return self._shader_output_source(UsdShade.Shader(attr.GetPrim()),
                                          UsdShade.Utils.GetBaseNameAndType(attr.GetName())[0],
                                          width, where, missing)

    def _shader_output_source(self, node: UsdShade.Shader, output: str, width: int, where: str,
                              missing: tuple) -> _Source:
        npath = str(node.GetPath())
        node_id = node.GetShaderId() if node else None
        if node_id is None:
            self.warn(npath, "connected node has no info:id; not supported, used a neutral value")
            return _Const(np.asarray(missing, np.float64))
        node_id = str(node_id)
        if node_id.startswith("UsdPrimvarReader_"):
            varname = self._const_input(node, "varname", "", where)
            fb_width = {"float": 1, "float2": 2, "float3": 3, "normal": 3, "point": 3, "vector": 3,
                        "float4": 4, "int": 1}.get(node_id.split("_", 1)[1], width)
            fallback = self._const_input(node, "fallback", (0.0,) * fb_width, where)
            fb = np.asarray(fallback, np.float64).reshape(-1)
            fb = np.resize(fb, width) if len(fb) != width else fb
            return _PrimvarSource(shader_path=npath, varname=str(varname), fallback=fb, width=width)
        if node_id == "UsdUVTexture":
            return self._texture_source(node, output, width, where, missing)
        if node_id == "UsdTransform2d":
            inner = self._input_source(node, "in", (0.0, 0.0), 2, where, missing=(0.0, 0.0))
            scale = np.asarray(self._const_input(node, "scale", (1.0, 1.0), where), np.float64)
            rotation = float(self._const_input(node, "rotation", 0.0, where))
            translation = np.asarray(self._const_input(node, "translation", (0.0, 0.0), where), np.float64)
            return _Transform2d(inner=inner, scale=scale, rotation_deg=rotation, translation=translation)
        self.warn(npath, f"shader {node_id!r} is not supported (UsdPrimvarReader_*, UsdUVTexture, "
                         "UsdTransform2d are); used a neutral value")
        return _Const(np.asarray(missing, np.float64))

    def _texture_source(self, node: UsdShade.Shader, output: str, width: int, where: str,
                        missing: tuple) -> _Source:
        npath = str(node.GetPath())
        if width == 1:
            channels = (_CHANNELS.get(output, (0, 0, 0))[0],)
        else:
            channels = _CHANNELS.get(output, (0, 1, 2))[:width]
            if output not in _CHANNELS:
                self.warn(npath, f"unknown UsdUVTexture output {output!r}; read rgb")
        scale = np.asarray(self._const_input(node, "scale", (1.0, 1.0, 1.0, 1.0), where), np.float64)
        bias = np.asarray(self._const_input(node, "bias", (0.0, 0.0, 0.0, 0.0), where), np.float64)
        fb_inp = node.GetInput("fallback")
        if fb_inp and fb_inp.GetAttr().HasAuthoredValue():
            fallback = np.resize(np.asarray(fb_inp.Get(), np.float64).reshape(-1), 4)
        else:  # a neutral value for this input, not the spec's black (0, 0, 0, 1)
            m = np.asarray(missing, np.float64).reshape(-1)
            fallback = np.full(4, m[0]) if len(m) == 1 else np.concatenate([m[:3], [1.0]])
        wrap = []
        for axis in ("wrapS", "wrapT"):
            mode = str(self._const_input(node, axis, "useMetadata", where))
            if mode not in ("repeat", "clamp", "mirror", "black", "useMetadata"):
                self.warn(npath, f"{axis} {mode!r} unknown; used repeat")
            wrap.append(mode if mode in ("clamp", "mirror", "black") else "repeat")
        st_src = self._input_source(node, "st", (0.0, 0.0), 2, where, missing=(0.0, 0.0))
        if isinstance(st_src, _Const):
            self.warn(npath, "inputs:st is not connected to a primvar reader; sampled the texture at the "
                             f"constant st {tuple(float(x) for x in st_src.value)}")
        color_space = str(self._const_input(node, "sourceColorSpace", "auto", where))
        image = self._texture_image(node, npath, color_space, where)
        if image is None:
            self.warn(npath, f"texture not loaded; used the fallback {tuple(float(x) for x in fallback[:3])}")
        return _TextureSource(shader_path=npath, image=image, st=st_src, scale=scale, bias=bias,
                              fallback=fallback, wrap_s=wrap[0], wrap_t=wrap[1], channels=channels)

    def _texture_image(self, node: UsdShade.Shader, npath: str, color_space: str, where: str
                       ) -> np.ndarray | None:
        inp = node.GetInput("file")
        value = inp.Get(self.time) if inp else None
        if not isinstance(value, Sdf.AssetPath) or not value.path:
            self.warn(npath, "UsdUVTexture has no inputs:file")
            return None
        if "<UDIM>" in value.path:
            self.warn(npath, f"UDIM texture {value.path!r} is not supported")
            return None
        resolved = self._resolve_asset(inp.GetAttr(), value)
        if not resolved:
            self.warn(npath, f"texture file {value.path!r} not found")
            return None
        cache_key = (resolved, color_space)
        if cache_key not in self.images:
            try:
                image = self._open_image(resolved)
            except Exception as exc:  # Pillow raises many types for unreadable images
                self.warn(npath, f"cannot load texture {resolved!r} ({type(exc).__name__}: {exc})")
                self.images[cache_key] = None
                return None
            pixels = image.pixels.copy()
            if color_space == "sRGB" or (color_space == "auto" and image.bits == 8):
                pixels[:, :, :3] = _srgb_to_linear(pixels[:, :, :3])
            elif color_space not in ("raw", "auto"):
                self.warn(npath, f"sourceColorSpace {color_space!r} unknown; read as raw")
            self.images[cache_key] = pixels
        return self.images[cache_key]

    def _resolve_asset(self, attr: Usd.Attribute, value: Sdf.AssetPath) -> str | None:
        """The resolved path of an asset-valued attribute's value, or None. Falls back to the path relative to
        the layer that authored the value when the resolver gives nothing (e.g. a file that does not exist
        under the resolver's search rules but does beside that layer)."""
        resolved = value.resolvedPath
        if not resolved:
            for spec in attr.GetPropertyStack(self.time):
                if spec.HasDefaultValue():
                    candidate = spec.layer.ComputeAbsolutePath(value.path)
                    if candidate and Path(candidate).is_file():
                        resolved = candidate
                    break
        return resolved or None

    @staticmethod
    def _open_image(resolved: str) -> _Image:
        # through the asset resolver, so images inside .usdz packages load too
        asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
        if asset is None:
            raise OSError("the asset resolver cannot open it")
        return _load_image(io.BytesIO(asset.GetBuffer()))

    # -- lights and cameras --

    def _rigid(self, xf: np.ndarray, path: str, what: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(rigid [4, 4] transform, per-local-axis scale [3]) of a world transform; None if singular."""
        if not np.isfinite(xf).all():
            return None
        a3 = xf[:3, :3]
        scales = np.linalg.norm(a3, axis=0)
        out = np.eye(4)
        out[:3, 3] = xf[:3, 3]
        if np.allclose(a3.T @ a3, np.eye(3), atol=1e-12, rtol=0) and np.linalg.det(a3) > 0:
            out[:3, :3] = a3
            return out, np.ones(3)
        u, sing, vt = np.linalg.svd(a3)
        if sing.min() <= 1e-12 * max(sing.max(), 1e-300):
            return None
        if sing.max() / sing.min() > 1.0 + 1e-6:
            self.warn(path, f"world transform has a non-uniform scale or shear (singular values "
                            f"{', '.join(f'{s:.6g}' for s in sing)}); {what}")
        rot = u @ vt
        if np.linalg.det(rot) < 0:
            rot[:, 0] = -rot[:, 0]  # a mirror: the shapes are symmetric in local x
        out[:3, :3] = rot
        return out, scales

    def _read_light(self, prim: Usd.Prim) -> None:
        path = str(prim.GetPath())
        kinds = ((UsdLux.RectLight, "rect"), (UsdLux.DiskLight, "disk"), (UsdLux.SphereLight, "sphere"),
                 (UsdLux.DistantLight, "distant"), (UsdLux.DomeLight, "dome"), (UsdLux.DomeLight_1, "dome"))
        kind = next((k for schema, k in kinds if prim.IsA(schema)), None)
        if kind is None:
            self.warn(path, f"light type {prim.GetTypeName() or 'with LightAPI'} is not supported "
                            "(Rect/Disk/Sphere/Distant/DomeLight are); skipped")
            return
        api = UsdLux.LightAPI(prim)
        intensity = _f32(api.GetIntensityAttr().Get(self.time))
        exposure = _f32(api.GetExposureAttr().Get(self.time))
        color = np.array([_f32(c) for c in api.GetColorAttr().Get(self.time)])
        normalize = bool(api.GetNormalizeAttr().Get(self.time))
        if api.GetEnableColorTemperatureAttr().Get(self.time):
            kelvin = float(api.GetColorTemperatureAttr().Get(self.time))
            color = color * np.asarray(UsdLux.BlackbodyTemperatureAsRgb(kelvin), np.float64)
        diffuse = api.GetDiffuseAttr().Get(self.time)
        if diffuse is not None and abs(float(diffuse) - 1.0) > 1e-9:
            self.warn(path, f"inputs:diffuse {float(diffuse):g} (a non-physical multiplier) ignored")
        if prim.HasAPI(UsdLux.ShapingAPI):
            shaping = UsdLux.ShapingAPI(prim)
            cone = shaping.GetShapingConeAngleAttr().Get(self.time)
            focus = shaping.GetShapingFocusAttr().Get(self.time)
            ies = shaping.GetShapingIesFileAttr().Get(self.time)
            if (cone is not None and cone < 180) or (focus and focus != 0) or (ies and ies.path):
                self.warn(path, "light shaping (spot cone, focus, IES) is not supported; emitted unshaped")

        world = self.world(prim)
        if kind == "dome":
            world = world @ self._dome_pole_rotation(prim)
        rigid = self._rigid(world, path, f"sizes use the {kind} light's local axis scales"
                            if kind != "dome" else "the dome uses its rotation only")
        if rigid is None:
            self.warn(path, "world transform is singular (zero scale) or not finite; light skipped")
            return
        transform, scales = rigid
        texture, texture_file = None, ""
        if kind == "dome":
            if np.linalg.det(world[:3, :3]) < 0:
                self.warn(path, "mirrored dome transform; the environment is read without the mirror")
            texture, texture_file = self._dome_texture(prim, path)
        width = height = 1.0
        radius = 0.5
        angle = 0.53
        if kind == "rect":
            rect = UsdLux.RectLight(prim)
            width = _f32(rect.GetWidthAttr().Get(self.time)) * scales[0]
            height = _f32(rect.GetHeightAttr().Get(self.time)) * scales[1]
            tex = rect.GetTextureFileAttr().Get(self.time)
            if tex and tex.path:
                self.warn(path, "rect light texture is not supported; emitted uniformly")
        elif kind == "disk":
            radius = _f32(UsdLux.DiskLight(prim).GetRadiusAttr().Get(self.time)) * math.sqrt(scales[0] * scales[1])
        elif kind == "sphere":
            sphere = UsdLux.SphereLight(prim)
            radius = _f32(sphere.GetRadiusAttr().Get(self.time)) * float(np.prod(scales)) ** (1.0 / 3.0)
            if sphere.GetTreatAsPointAttr().Get(self.time):
                self.warn(path, "treatAsPoint is not supported; read as a sphere of its radius")
        elif kind == "distant":
            angle = _f32(UsdLux.DistantLight(prim).GetAngleAttr().Get(self.time))
        name = self._ours_str(prim, "gibench:name") or prim.GetName()
        room = -1
        if self.ours:
            attr = prim.GetAttribute("gibench:room")
            room = int(attr.Get()) if attr and attr.HasValue() else -1
        self.scene.lights.append(Light(
            name=self._unique(name, self.light_names), kind=kind, transform=transform,
            color=tuple(float(c) for c in color), intensity=intensity, exposure=exposure,
            normalize=normalize, width=float(width), height=float(height), radius=float(radius),
            angle=angle, room=room, texture=texture, texture_file=texture_file))

    def _dome_pole_rotation(self, prim: Usd.Prim) -> np.ndarray:
        """[4, 4] the rotation a renderer applies to the dome itself before its transform (UsdLux): none for a
        DomeLight (its top pole is local +Y); for a DomeLight_1, +90° about X (Y to Z) when ``poleAxis`` is
        ``Z``, or ``scene`` on a Z-up stage."""
        out = np.eye(4)
        if not prim.IsA(UsdLux.DomeLight_1):
            return out
        pole = UsdLux.DomeLight_1(prim).GetPoleAxisAttr().Get(self.time) or "scene"
        if pole == "scene":
            pole = "Z" if UsdGeom.GetStageUpAxis(self.stage) == UsdGeom.Tokens.z else "Y"
        if pole == "Z":
            out[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
        elif pole != "Y":
            self.warn(str(prim.GetPath()), f"poleAxis {pole!r} is not one of scene, Y, Z; read as Y")
        return out

    def _dome_texture(self, prim: Usd.Prim, path: str) -> tuple[np.ndarray | None, str]:
        """(lat-long pixels [H, W, 3] linear, resolved file) of a dome's ``inputs:texture:file``; (None, "") for a
        constant dome or, with a warning, for a texture that cannot be used."""
        schema = UsdLux.DomeLight_1(prim) if prim.IsA(UsdLux.DomeLight_1) else UsdLux.DomeLight(prim)
        attr = schema.GetTextureFileAttr()
        value = attr.Get(self.time)
        if not isinstance(value, Sdf.AssetPath) or not value.path:
            return None, ""
        fmt = schema.GetTextureFormatAttr().Get(self.time) or "automatic"
        if fmt not in ("automatic", "latlong"):
            self.warn(path, f"dome texture format {fmt!r} is not supported (latlong is); emitted as a constant "
                            "dome of the light's colour")
            return None, ""
        resolved = self._resolve_asset(attr, value)
        if not resolved:
            self.warn(path, f"dome texture file {value.path!r} not found; emitted as a constant dome of the light's "
                            "colour")
            return None, ""
        try:
            image = self._open_image(resolved)
        except Exception as exc:  # Pillow and the HDR readers raise many types for unreadable images
            self.warn(path, f"cannot load dome texture {resolved!r} ({type(exc).__name__}: {exc}); emitted as a "
                            "constant dome of the light's colour")
            return None, ""
        pixels = image.pixels[:, :, :3].astype(np.float32)
        if image.bits == 8:
            pixels = _srgb_to_linear(pixels).astype(np.float32)  # 8-bit images are sRGB-encoded
        h, w = pixels.shape[:2]
        if fmt == "automatic" and w != 2 * h:
            self.warn(path, f"dome texture {value.path!r} is {w}x{h}, not 2:1; read as latitude-longitude")
        bad = ~np.isfinite(pixels) | (pixels < 0)
        if bad.any():
            self.warn(path, f"dome texture {value.path!r}: {int(bad.any(axis=2).sum())} texel(s) negative or not "
                            "finite; set to 0")
            pixels = np.where(bad, 0.0, pixels).astype(np.float32)
        return pixels, resolved

    def _read_camera(self, prim: Usd.Prim) -> None:
        path = str(prim.GetPath())
        cam = UsdGeom.Camera(prim)
        if cam.GetProjectionAttr().Get(self.time) != UsdGeom.Tokens.perspective:
            self.warn(path, "orthographic camera is not supported; skipped")
            return
        xf = self.world(prim)
        if not np.isfinite(xf).all():
            self.warn(path, "world transform is not finite; camera skipped")
            return
        pos = xf[:3, 3]
        forward = _normalize(xf[:3, :3] @ np.array([0.0, 0.0, -1.0]))
        up = _normalize(xf[:3, :3] @ np.array([0.0, 1.0, 0.0]))
        focal = float(cam.GetFocalLengthAttr().Get(self.time))
        vap = float(cam.GetVerticalApertureAttr().Get(self.time))
        fov = math.degrees(2.0 * math.atan(0.5 * vap / focal)) if focal > 0 else 60.0
        dist = cam.GetFocusDistanceAttr().Get(self.time)
        finite_dist = bool(dist) and math.isfinite(dist) and dist > 0
        dist = float(dist) * float(np.linalg.norm(xf[:3, 2])) if finite_dist else 1.0
        name = self._unique(prim.GetName(), self.camera_names)
        self.scene.cameras.append(Camera(
            name=name, position=tuple(float(x) for x in pos), target=tuple(float(x) for x in pos + dist * forward),
            up=tuple(float(x) for x in up), fov_deg=fov))
        # what a view needs beyond a pinhole's frame: the clipping range (metres along the view axis, the
        # transform's scale and the stage's units applied) and the aperture's aspect ratio
        hap = float(cam.GetHorizontalApertureAttr().Get(self.time))
        clip = cam.GetClippingRangeAttr().Get(self.time)
        scale = float(np.linalg.norm(xf[:3, 2]))
        near, far = (float(clip[0]) * scale, float(clip[1]) * scale) if clip is not None else (0.0, math.inf)
        if not (0.0 <= near < far):
            self.warn(path, f"clippingRange {tuple(clip)} is not 0 <= near < far; views from it are not clipped")
            near, far = 0.0, math.inf
        fstop = cam.GetFStopAttr().Get(self.time)
        if fstop and float(fstop) > 0:
            self.warn(path, f"fStop {float(fstop):g} (depth of field) is not supported; rendered as a pinhole")
        if not focal > 0 or not vap > 0:
            self.warn(path, "focalLength or verticalAperture is not positive; used a 60° vertical field of view")
        self.stage_cameras[name] = {"prim": path, "near": near, "far": far if math.isfinite(far) else None,
                                    "aspect": hap / vap if vap > 0 and hap > 0 else None}
