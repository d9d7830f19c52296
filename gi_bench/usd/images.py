"""High-dynamic-range images the USD reader loads: OpenEXR and Radiance RGBE (.hdr), from bytes.

Textures (``UsdUVTexture``) and dome-light maps (``DomeLight`` ``inputs:texture:file``) come
through the asset resolver as a byte buffer (a file, or a member of a .usdz package). Pillow
reads the 8- and 16-bit formats (PNG, JPEG, ...); this module reads the two floating-point
formats a lighting artist uses:

- **OpenEXR** (magic ``76 2f 31 01``): with the OpenEXR package (a dependency of gi-bench),
  the ``R G B`` channels (or ``Y`` for a luminance image) and ``A`` when present, of the
  first part, as float32; half and uint channels are converted. Values are linear.
- **Radiance RGBE** (header ``#?RADIANCE`` or ``#?RGBE``): the 32-bit ``32-bit_rle_rgbe``
  format with flat or new-style run-length encoded scanlines, the standard ``-Y H +X W``
  orientation; ``EXPOSURE`` lines in the header divide the values, as the format specifies.
  Old-style RLE and the XYZE format are refused with a one-line reason. A texel decodes as
  ``mantissa · 2^(exponent − 136)`` (the convention of ``rgbe.c`` and most loaders; Radiance's own
  tools add half a mantissa step).

Both return ``[H, W, C]`` float32 (C = 3, or 4 with alpha), row 0 the top of the image.
"""

from __future__ import annotations

import os
import re
import tempfile

import numpy as np

EXR_MAGIC = b"\x76\x2f\x31\x01"
RGBE_MAGICS = (b"#?RADIANCE", b"#?RGBE")


class ImageFormatError(ValueError):
    """The bytes are not a readable image of the format they claim."""


def is_exr(data: bytes) -> bool:
    return data[:4] == EXR_MAGIC


def is_rgbe(data: bytes) -> bool:
    return any(data.startswith(m) for m in RGBE_MAGICS)


def read_exr_bytes(data: bytes) -> np.ndarray:
    """[H, W, 3 or 4] float32 of an OpenEXR file's bytes (first part; RGB(A) or Y(A))."""
    import OpenEXR

    # OpenEXR opens files by name: a buffer from the resolver (maybe inside a .usdz) goes through a scratch file
    fd, name = tempfile.mkstemp(suffix=".exr")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        try:
            with OpenEXR.File(name, separate_channels=True) as exr:
                channels = {k: np.array(v.pixels, dtype=np.float32) for k, v in exr.channels().items()}
        except Exception as exc:  # noqa: BLE001 - OpenEXR reports every failure as RuntimeError or similar
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ImageFormatError(f"not a readable OpenEXR image ({detail})") from None
    finally:
        os.unlink(name)
    # channel names may carry a layer prefix ("diffuse.R"): take the first layer that has colour
    by_suffix: dict[str, np.ndarray] = {}
    for key in sorted(channels, key=lambda k: (k.count("."), k)):
        by_suffix.setdefault(key.rsplit(".", 1)[-1], channels[key])
    if all(c in by_suffix for c in "RGB"):
        rgb = [by_suffix[c] for c in "RGB"]
    elif "Y" in by_suffix:
        rgb = [by_suffix["Y"]] * 3
    else:
        raise ImageFormatError(f"OpenEXR image has no R, G, B or Y channel (has {', '.join(sorted(channels))})")
    planes = rgb + ([by_suffix["A"]] if "A" in by_suffix else [])
    if any(p.ndim != 2 or p.shape != planes[0].shape for p in planes):
        raise ImageFormatError("OpenEXR channels are not full-resolution 2-D images (subsampled or deep?)")
    return np.ascontiguousarray(np.stack(planes, axis=2), dtype=np.float32)


_RES = re.compile(rb"^([-+])Y (\d+) ([-+])X (\d+)$")


def read_rgbe_bytes(data: bytes) -> np.ndarray:
    """[H, W, 3] float32 of a Radiance RGBE (.hdr) file's bytes."""
    pos = 0
    exposure = 1.0
    fmt = None
    lines = []
    while True:  # header: lines up to an empty line
        end = data.find(b"\n", pos)
        if end < 0:
            raise ImageFormatError("Radiance header is not terminated by an empty line")
        line = data[pos:end].rstrip(b"\r")
        pos = end + 1
        if not line:
            break
        lines.append(line)
        if line.startswith(b"FORMAT="):
            fmt = line[7:].strip()
        elif line.startswith(b"EXPOSURE="):
            try:
                exposure *= float(line[9:].strip())
            except ValueError:
                raise ImageFormatError(f"bad Radiance header line {line[:40]!r}") from None
    if fmt is not None and fmt != b"32-bit_rle_rgbe":
        raise ImageFormatError(f"Radiance FORMAT {fmt.decode(errors='replace')!r} is not supported "
                               "(32-bit_rle_rgbe is)")
    end = data.find(b"\n", pos)
    res = _RES.match(data[pos:end if end >= 0 else len(data)].rstrip(b"\r"))
    if not res:
        raise ImageFormatError("Radiance resolution line is not of the form '-Y H +X W'")
    if res.group(1) != b"-" or res.group(3) != b"+":
        raise ImageFormatError("Radiance image orientation other than '-Y H +X W' is not supported")
    height, width = int(res.group(2)), int(res.group(4))
    if height < 1 or width < 1:
        raise ImageFormatError(f"Radiance image of {width}x{height} pixels")
    pos = end + 1
    buf = np.frombuffer(data, np.uint8)
    out = np.empty((height, width, 4), np.uint8)
    for y in range(height):
        new_rle = (8 <= width < 0x8000 and pos + 4 <= len(buf) and buf[pos] == 2 and buf[pos + 1] == 2
                   and not buf[pos + 2] & 0x80)
        if not new_rle:  # flat scanline (old-style RLE is not supported)
            stop = pos + 4 * width
            if stop > len(buf):
                raise ImageFormatError(f"Radiance data ends in scanline {y} of {height}")
            row = buf[pos:stop].reshape(width, 4)
            if (row[:, :3] == 1).all(axis=1).any():
                raise ImageFormatError("old-style run-length encoded Radiance data is not supported")
            out[y] = row
            pos = stop
            continue
        if (int(buf[pos + 2]) << 8 | int(buf[pos + 3])) != width:
            raise ImageFormatError(f"Radiance scanline {y} has the wrong length")
        pos += 4
        for c in range(4):
            x = 0
            while x < width:
                if pos >= len(buf):
                    raise ImageFormatError(f"Radiance data ends in scanline {y} of {height}")
                count = int(buf[pos])
                pos += 1
                if count > 128:  # a run
                    count -= 128
                    if x + count > width or pos >= len(buf):
                        raise ImageFormatError(f"Radiance run overflows scanline {y}")
                    out[y, x:x + count, c] = buf[pos]
                    pos += 1
                else:  # literal values
                    if count == 0 or x + count > width or pos + count > len(buf):
                        raise ImageFormatError(f"Radiance literal overflows scanline {y}")
                    out[y, x:x + count, c] = buf[pos:pos + count]
                    pos += count
                x += count
    e = out[:, :, 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - (128 + 8)), 0.0)
    rgb = out[:, :, :3].astype(np.float64) * scale[..., None]  # mantissa · 2^(e − 136), as rgbe.c and stb_image
    return (rgb / exposure).astype(np.float32)


def write_rgbe(path: str | os.PathLike, pixels: np.ndarray) -> None:
    """Write [H, W, 3] linear values as a flat (not run-length encoded) Radiance file (for tests and tools)."""
    px = np.asarray(pixels, np.float64)
    h, w = px.shape[:2]
    peak = px.max(axis=2)
    mant, exp = np.frexp(peak)
    rgbe = np.zeros((h, w, 4), np.uint8)
    ok = peak > 1e-32
    scale = np.where(ok, mant * 256.0 / np.where(ok, peak, 1.0), 0.0)
    rgbe[..., :3] = np.where(ok[..., None], np.clip(px * scale[..., None], 0, 255), 0).astype(np.uint8)
    rgbe[..., 3] = np.where(ok, exp + 128, 0).astype(np.uint8)
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode()
    with open(path, "wb") as f:
        f.write(header + rgbe.tobytes())


__all__ = ["ImageFormatError", "is_exr", "is_rgbe", "read_exr_bytes", "read_rgbe_bytes", "write_rgbe"]
