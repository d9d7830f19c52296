"""Image files of a view: one multi-layer float32 OpenEXR per image, and an 8-bit PNG preview.

`write_exr(path, layers)` writes named layers (``{name: [H, W] or [H, W, C] array}``) into ONE
scanline EXR, every channel float32 and ZIP-compressed. Channel names follow the usual
``layer.channel`` convention so that any EXR tool shows the layers:

- the layer named `BEAUTY` (``"beauty"``) is written as the top-level ``R, G, B`` (``A``)
  channels, which viewers display by default;
- ``normal`` and ``position`` get ``.X .Y .Z``, ``depth`` gets ``.Z`` (`DEFAULT_CHANNELS`);
- any other layer of 1 / 3 / 4 channels gets ``.V`` / ``.R .G .B`` / ``.R .G .B .A``;
  other channel counts, or other names, are passed with ``channels={"layer": ("a", "b")}``.

EXR stores channels sorted by name, so the layer order, each layer's channel order and
whether it was a 2-D array are kept in the header attribute `LAYOUT_ATTRIBUTE` (a JSON
string). `read_exr(path)` uses it to return exactly the dict that was written (bit-exact
float32); for an EXR written by another program (no such attribute) it groups channels by
the part before the last ``.`` (top-level channels form ``beauty``) and orders each group
``R G B A`` / ``X Y Z`` / alphabetically. Files appear only complete: each is written to a
``.tmp-`` sibling, flushed, and renamed over the final name.

`write_png_preview(path, rgb_linear)` is a fixed tone map (`tone_map`), for looking, never
for measuring: exposure ``k = 1 / Y99`` with ``Y99`` the 99th percentile of the image's own
Rec.709 luminance ``Y = 0.2126 R + 0.7152 G + 0.0722 B`` (non-finite and negative values
count as 0; ``k = 1`` when ``Y99`` is 0), then ``clip(k · rgb, 0, 1)``, the sRGB transfer
function (IEC 61966-2-1: ``12.92 x`` up to 0.0031308, else ``1.055 x^(1/2.4) − 0.055``) and
rounding to 8 bits.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from gi_bench.errors import UsageError
from gi_bench.files import TEMP_PREFIX, atomic_write_bytes, fsync_dir, new_token

BEAUTY = "beauty"
LAYOUT_ATTRIBUTE = "gi_bench_layers"
DEFAULT_CHANNELS: dict[str, tuple[str, ...]] = {
    "normal": ("X", "Y", "Z"),
    "position": ("X", "Y", "Z"),
    "depth": ("Z",),
}
_BY_COUNT: dict[int, tuple[str, ...]] = {1: ("V",), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}
_KNOWN_ORDERS: tuple[tuple[str, ...], ...] = (("R", "G", "B", "A"), ("X", "Y", "Z", "W"), ("U", "V"))
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def _openexr():
    try:
        import OpenEXR
    except ImportError:
        raise UsageError("the OpenEXR Python package is not installed; install it with "
                         "'pip install OpenEXR' (gi-bench's dependencies)") from None
    return OpenEXR


def channel_names(layer: str, count: int, channels: dict[str, tuple[str, ...]] | None = None) -> tuple[str, ...]:
    """The channel suffixes of `layer` with `count` channels (module docstring rules)."""
    names = (channels or {}).get(layer)
    if names is None:
        names = DEFAULT_CHANNELS.get(layer)
        if names is not None and len(names) != count:
            names = None
    if names is None:
        names = _BY_COUNT.get(count)
    if names is None:
        raise ValueError(f"layer {layer!r} has {count} channels; name them with channels={{{layer!r}: (...)}}")
    names = tuple(str(c) for c in names)
    if len(names) != count or len(set(names)) != count or any(not c or "." in c for c in names):
        raise ValueError(f"layer {layer!r}: need {count} distinct channel names without '.', got {names}")
    return names


def _full_name(layer: str, channel: str) -> str:
    return channel if layer == BEAUTY else f"{layer}.{channel}"


def write_exr(path: str | os.PathLike, layers: dict[str, np.ndarray],
              channels: dict[str, tuple[str, ...]] | None = None) -> Path:
    """Write `layers` ({name: [H, W] or [H, W, C]}, all the same H × W) as one float32 EXR.

    Values are cast to float32 (NaN and inf are kept). The write is atomic. Returns the path.
    Raises ValueError for malformed layers and `UsageError` when the file cannot be written.
    """
    OpenEXR = _openexr()
    path = Path(path)
    if not layers:
        raise ValueError("write_exr needs at least one layer")
    size: tuple[int, int] | None = None
    pixels: dict[str, np.ndarray] = {}
    layout: list[list] = []
    for layer, array in layers.items():
        if not isinstance(layer, str) or not layer or layer.startswith(".") or layer.endswith("."):
            raise ValueError(f"bad layer name {layer!r}: use a non-empty name that does not start or end with '.'")
        a = np.asarray(array)
        if a.ndim not in (2, 3) or a.shape[0] < 1 or a.shape[1] < 1 or (a.ndim == 3 and a.shape[2] < 1):
            raise ValueError(f"layer {layer!r} must be [H, W] or [H, W, C] with H, W, C >= 1; got shape {a.shape}")
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer) or a.dtype == bool):
            raise ValueError(f"layer {layer!r} has dtype {a.dtype}; expected numbers")
        if size is None:
            size = a.shape[:2]
        elif a.shape[:2] != size:
            raise ValueError(f"layer {layer!r} is {a.shape[0]}×{a.shape[1]} but earlier layers are {size[0]}×{size[1]}")
        planar = a.ndim == 2
        a3 = a[:, :, None] if planar else a
        names = channel_names(layer, a3.shape[2], channels)
        for k, c in enumerate(names):
            full = _full_name(layer, c)
            if full in pixels:
                raise ValueError(f"channel {full!r} is written twice (layer {layer!r})")
            pixels[full] = np.ascontiguousarray(a3[:, :, k], dtype=np.float32)
        layout.append([layer, list(names), planar])
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              LAYOUT_ATTRIBUTE: json.dumps(layout)}
    tmp = path.with_name(f"{TEMP_PREFIX}{path.name}-{new_token()}")
    try:
        OpenEXR.File(header, pixels).write(str(tmp))  # the File takes over the dict: pass a fresh one
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).splitlines()[0]
        raise UsageError(f"cannot write EXR {str(path)!r}: {reason}") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    fsync_dir(path.parent)
    return path


def _order(names: list[str]) -> list[str]:
    for known in _KNOWN_ORDERS:
        if set(names) <= set(known):
            return [c for c in known if c in names]
    return sorted(names)


def read_exr(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The layers of an EXR file as float32 arrays ([H, W, C], or [H, W] where written 2-D).

    Raises `UsageError` (one line) when the file is missing or not a readable EXR.
    """
    OpenEXR = _openexr()
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"EXR file {str(path)!r} does not exist" if not path.exists()
                         else f"{str(path)!r} is not a file; expected an EXR image")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            layout = f.header().get(LAYOUT_ATTRIBUTE)  # the header is emptied when the file closes
            chans = {name: np.array(ch.pixels, dtype=np.float32) for name, ch in f.channels().items()}
    except Exception as exc:  # noqa: BLE001 - OpenEXR reports every failure as RuntimeError or similar
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"cannot read {str(path)!r} as an OpenEXR image ({detail}); "
                         "is it a complete .exr file?") from None
    if any(a.ndim != 2 for a in chans.values()):
        raise UsageError(f"{str(path)!r} holds channels that are not 2-D images (deep or subsampled EXR?)")
    groups: list[tuple[str, list[str], bool]] = []
    if isinstance(layout, str):
        try:
            groups = [(str(layer), [str(c) for c in names], bool(planar))
                      for layer, names, planar in json.loads(layout)]
        except (ValueError, TypeError):
            groups = []
        if any(_full_name(layer, c) not in chans for layer, names, _ in groups for c in names):
            groups = []
    if not groups:
        by_layer: dict[str, list[str]] = {}
        for name in chans:
            layer, _, c = name.rpartition(".")
            by_layer.setdefault(layer or BEAUTY, []).append(c)
        groups = [(layer, _order(names), False) for layer, names in sorted(by_layer.items())]
    out: dict[str, np.ndarray] = {}
    for layer, names, planar in groups:
        stack = np.stack([chans[_full_name(layer, c)] for c in names], axis=-1)
        out[layer] = stack[:, :, 0] if planar and stack.shape[2] == 1 else stack
    return out


def tone_map(rgb_linear: np.ndarray, exposure: float | None = None) -> tuple[np.ndarray, float]:
    """([H, W, 3] uint8 sRGB, exposure k) of a linear RGB image (rules: module docstring).

    exposure: use this k instead of 1 / (99th-percentile luminance), e.g. to show two images
    of the same view at the same exposure.
    """
    rgb = np.asarray(rgb_linear, dtype=np.float64)
    if rgb.ndim != 3 or rgb.shape[2] < 3:
        raise ValueError(f"expected an [H, W, 3] RGB image, got shape {rgb.shape}")
    rgb = rgb[:, :, :3]
    rgb = np.where(np.isfinite(rgb), np.maximum(rgb, 0.0), 0.0)
    if exposure is None:
        y99 = float(np.percentile(rgb @ LUMINANCE, 99.0)) if rgb.size else 0.0
        exposure = 1.0 / y99 if y99 > 0.0 else 1.0
    x = np.clip(rgb * float(exposure), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8), float(exposure)


def write_png_preview(path: str | os.PathLike, rgb_linear: np.ndarray, exposure: float | None = None) -> float:
    """Write the tone-mapped 8-bit PNG of a linear RGB image atomically; returns the exposure used."""
    from PIL import Image

    image, k = tone_map(rgb_linear, exposure)
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as exc:
        raise UsageError(f"cannot write PNG {str(path)!r}: {exc.strerror or exc}") from None
    return k
