"""What the glTF, OBJ and PLY readers share: warnings, the frame change, normals, textures, colours.

Every reader collects its warnings in a `WarningLog` (``"<element>: <what>"``, each emitted once as a
`MeshFileWarning`) and builds its meshes with `build_mesh`, which applies the frame change and makes the
vertex normals agree with the winding (the rule of `gi_bench.scene`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gi_bench.scene import Mesh

# (x, y, z) in a Y-up file -> (x, -z, y) in gi-bench's Z-up frame: +90 degrees about X, a proper rotation.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
UP_AXES = ("y", "z")

DEFAULT_ALBEDO = (0.5, 0.5, 0.5)  # a surface without any colour or material


class MeshFileWarning(UserWarning):
    """Something in a glTF, OBJ or PLY file was skipped or approximated while reading it."""


@dataclass
class WarningLog:
    """Warnings ``"<element>: <message>"`` in the order they arose, each once, also emitted as `MeshFileWarning`."""

    messages: list[str] = field(default_factory=list)
    _seen: set[str] = field(default_factory=set)

    def warn(self, element: str, message: str) -> None:
        text = f"{element}: {message}"
        if text in self._seen:
            return
        self._seen.add(text)
        self.messages.append(text)
        warnings.warn(text, MeshFileWarning, stacklevel=3)


def unique(name: str, taken: set[str]) -> str:
    """``name``, or ``name_k`` with the smallest k >= 1 not taken; the result is added to ``taken``."""
    candidate, k = name, 1
    while candidate in taken:
        candidate = f"{name}_{k}"
        k += 1
    taken.add(candidate)
    return candidate


def frame_rotation(up_axis: str) -> np.ndarray:
    """[3, 3] rotation from a file whose up axis is `up_axis` ('y' or 'z') into gi-bench's Z-up frame."""
    if up_axis not in UP_AXES:
        raise ValueError(f"up axis must be one of {UP_AXES}, not {up_axis!r}")
    return Y_UP_TO_Z_UP.copy() if up_axis == "y" else np.eye(3)


# --- colours --------------------------------------------------------------------------------


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB transfer function inverted (IEC 61966-2-1), for values in [0, 1]."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def clip_unit(values: np.ndarray, log: WarningLog, element: str, what: str) -> np.ndarray:
    """``values`` clipped to [0, 1], with one warning naming `element` when anything was outside."""
    values = np.asarray(values, np.float64)
    finite = np.where(np.isfinite(values), values, 0.0)
    if not np.isfinite(values).all() or finite.min(initial=0.0) < 0.0 or finite.max(initial=0.0) > 1.0:
        log.warn(element, f"{what} outside [0, 1] (range {finite.min():.6g} .. {finite.max():.6g}) clipped to [0, 1]")
    return np.clip(finite, 0.0, 1.0)


def clip_non_negative(values: np.ndarray, log: WarningLog, element: str, what: str) -> np.ndarray:
    values = np.asarray(values, np.float64)
    finite = np.where(np.isfinite(values), values, 0.0)
    if not np.isfinite(values).all() or finite.min(initial=0.0) < 0.0:
        log.warn(element, f"{what} has negative or non-finite values; clipped to 0")
    return np.maximum(finite, 0.0)


def rgb3(value, default: tuple[float, ...]) -> np.ndarray:
    """The first three numbers of `value` (a grey scalar is repeated), else `default`."""
    if value is None:
        return np.asarray(default, np.float64)
    arr = np.asarray(value, np.float64).reshape(-1)
    if len(arr) == 1:
        arr = np.repeat(arr, 3)
    if len(arr) < 3:
        raise ValueError(f"expected 3 colour components, got {len(arr)}")
    return arr[:3]


# --- textures -------------------------------------------------------------------------------


def image_pixels(image) -> tuple[np.ndarray, bool]:
    """A Pillow image as float [H, W, 4] RGBA in [0, 1] (not colour-decoded), and whether it holds integers."""
    image.load()
    mode = image.mode
    if mode.startswith("I;16") or mode == "I":
        raw = np.asarray(image, dtype=np.float64)
        arr = raw / (65535.0 if mode != "I" or raw.max(initial=0) > 255 else 255.0)
        arr = np.repeat(arr[:, :, None], 3, axis=2)
        out = np.concatenate([arr, np.ones(arr.shape[:2] + (1,))], axis=2)
        return out.astype(np.float32), True
    if mode == "F":
        arr = np.asarray(image, dtype=np.float64)
        out = np.concatenate([np.repeat(arr[:, :, None], 3, axis=2), np.ones(arr.shape + (1,))], axis=2)
        return out.astype(np.float32), False
    arr = np.asarray(image.convert("RGBA"), dtype=np.float32) / 255.0
    return arr, True


def decoded_texture(image) -> np.ndarray:
    """[H, W, 4] of a colour texture: RGB sRGB-decoded when the image holds integers (8 or 16 bit), alpha as is."""
    pixels, integer = image_pixels(image)
    if integer:
        pixels = pixels.copy()
        pixels[:, :, :3] = srgb_to_linear(pixels[:, :, :3])
    return pixels


def _wrap(i: np.ndarray, n: int, mode: str) -> np.ndarray:
    if mode == "clamp":
        return np.clip(i, 0, n - 1)
    if mode == "mirror":
        m = np.mod(i, 2 * n)
        return np.where(m < n, m, 2 * n - 1 - m)
    return np.mod(i, n)


def sample_bilinear(pixels: np.ndarray, uv: np.ndarray, wrap_s: str = "repeat", wrap_t: str = "repeat") -> np.ndarray:
    """Bilinear lookup of [H, W, C] `pixels` at [K, 2] texture coordinates with v = 0 at the image's bottom row.

    Texel centres lie at ((i + 0.5) / W, 1 − (j + 0.5) / H); `wrap_s`/`wrap_t` are repeat, clamp or mirror.
    """
    h, w = pixels.shape[:2]
    x = uv[:, 0].astype(np.float64) * w - 0.5
    y = (1.0 - uv[:, 1].astype(np.float64)) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    xa, xb = _wrap(x0, w, wrap_s), _wrap(x0 + 1, w, wrap_s)
    ya, yb = _wrap(y0, h, wrap_t), _wrap(y0 + 1, h, wrap_t)
    p = pixels.astype(np.float64)
    top = p[ya, xa] * (1 - fx) + p[ya, xb] * fx
    bottom = p[yb, xa] * (1 - fx) + p[yb, xb] * fx
    return top * (1 - fy) + bottom * fy


def face_texture(pixels: np.ndarray, uv: np.ndarray, faces: np.ndarray, wrap_s: str = "repeat",
                 wrap_t: str = "repeat") -> np.ndarray:
    """[F, C] per-face value of a texture: the mean of bilinear samples at the three corner UVs and the centroid UV.

    `uv` [V, 2] per vertex (v = 0 at the bottom row), `faces` [F, 3].
    """
    corners = np.asarray(uv, np.float64)[faces]  # [F, 3, 2]
    points = np.concatenate([corners, corners.mean(axis=1, keepdims=True)], axis=1)  # [F, 4, 2]
    samples = sample_bilinear(pixels, points.reshape(-1, 2), wrap_s, wrap_t)
    return samples.reshape(len(faces), 4, -1).mean(axis=1)


# --- geometry -------------------------------------------------------------------------------


def _normalize(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _raw_face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def _flat(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One vertex per face corner with the face's flat normal ((0, 0, 1) for a degenerate face)."""
    n = _normalize(_raw_face_normals(v, f))
    n[np.linalg.norm(n, axis=1) == 0] = (0.0, 0.0, 1.0)
    return v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3), np.repeat(n, 3, axis=0)


def agreeing_normals(v: np.ndarray, f: np.ndarray, n: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Vertex normals that lie in the front hemisphere of every face they belong to (the winding is the truth).

    A normal opposite to the area-weighted normal of its faces is flipped, a zero one replaced by it; faces whose
    corners still disagree get their own three vertices with the flat normal. Returns (vertices, faces, normals,
    normals flipped or replaced, faces given flat normals).
    """
    raw = _raw_face_normals(v, f)
    valid = np.linalg.norm(raw, axis=1) > 0
    n = _normalize(np.where(np.isfinite(n), n, 0.0))
    acc = np.zeros_like(v)
    np.add.at(acc, f.reshape(-1), np.repeat(raw, 3, axis=0))
    zero = (np.linalg.norm(n, axis=1) == 0) & (np.linalg.norm(acc, axis=1) > 0)
    flip = (np.einsum("vc,vc->v", n, acc) < 0) & ~zero
    n[flip] = -n[flip]
    n[zero] = _normalize(acc[zero])
    dots = np.einsum("fkc,fc->fk", n[f], raw)
    bad = np.flatnonzero(((dots <= 0) & valid[:, None]).any(axis=1))
    if len(bad):
        fv, ff, fn = _flat(v, f[bad])
        f = f.copy()
        f[bad] = len(v) + ff
        v = np.concatenate([v, fv])
        n = np.concatenate([n, fn])
    return v, f, n, int(flip.sum() + zero.sum()), int(len(bad))


def build_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None, material: str,
               log: WarningLog, element: str, face_albedo: np.ndarray | None = None) -> Mesh | None:
    """A `Mesh` from world-space (gi-bench frame) `vertices` [V, 3], `faces` [F, 3] (CCW from the front) and
    optional vertex `normals` [V, 3]; None (with a warning) when no face is left.

    Faces with an index outside the vertices are dropped (warned). Without normals every face gets its flat
    normal (vertices unwelded per face); given normals are made to agree with the winding (`agreeing_normals`,
    warned when that changed any).
    """
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    ok = ((f >= 0) & (f < len(v))).all(axis=1)
    if not ok.all():
        log.warn(element, f"{int((~ok).sum())} face(s) index vertices that do not exist; dropped")
        f = f[ok]
        if face_albedo is not None:
            face_albedo = face_albedo[ok]
    if len(f) == 0:
        log.warn(element, "no triangles; skipped")
        return None
    if normals is None:
        v, f, n = _flat(v, f)
    else:
        n = np.asarray(normals, np.float64).reshape(-1, 3)
        if len(n) != len(v):
            log.warn(element, f"{len(n)} vertex normals for {len(v)} vertices; used flat normals")
            v, f, n = _flat(v, f)
        else:
            v, f, n, fixed, unwelded = agreeing_normals(v, f, n)
            if fixed or unwelded:
                log.warn(element, f"vertex normals disagreed with the winding: {fixed} flipped or replaced, "
                                  f"{unwelded} face(s) given flat normals")
    return Mesh(name=name, vertices=v, faces=f, normals=n, material=material, face_albedo=face_albedo)


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """[N, 3] points through a [4, 4] column-vector transform."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    return p @ matrix[:3, :3].T + matrix[:3, 3]


def transform_normals(matrix: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """[N, 3] unit normals through the inverse transpose of a [4, 4] transform's linear part."""
    a = matrix[:3, :3]
    try:
        inv_t = np.linalg.inv(a).T
    except np.linalg.LinAlgError:
        inv_t = a
    return _normalize(np.asarray(normals, np.float64).reshape(-1, 3) @ inv_t.T)


def frame_with_minus_z(direction: np.ndarray, position: np.ndarray) -> np.ndarray:
    """[4, 4] rigid transform whose local −Z points along `direction` and whose origin is `position`."""
    z = -_normalize(np.asarray(direction, np.float64).reshape(3))
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = _normalize(np.cross(helper, z))
    y = np.cross(z, x)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, y, z, position
    return out
