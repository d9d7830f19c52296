"""Image metrics on rendered views: predicted against reference shaded radiance.

Inputs are views of shaded radiance ``albedo · E / π + emission`` (W·sr⁻¹·m⁻², linear Rec.709 RGB):

    pred: [H, W, 3] float  finite, >= 0
    gt:   [H, W, 3] float  same shape
    mask: [H, W] bool or None  True where a pixel has a query point; None means every pixel

Pixels where ``mask`` is False (no query: e.g. a ray that left the scene) are left out of every
pixel-wise mean and of the exposure estimate. LPIPS is not pixel-wise and ignores no pixels.

The one fixed tone mapping (``tonemap``), used by PSNR, SSIM and LPIPS, so that every model is
compared on the same display-referred image:

1. exposure ``k = 1 / P99(Y_gt)``, the 99th percentile (numpy's linear interpolation) of the
   reference's luminance ``Y = 0.2126 R + 0.7152 G + 0.0722 B`` over the masked pixels. The
   prediction never influences it. If that percentile is 0, the maximum luminance is used; if the
   reference is black everywhere, ``k = 1``.
2. ``x ↦ clip(k · x, 0, 1)`` per channel (about 1 % of reference pixels saturate);
3. the sRGB OETF: ``12.92 x`` for ``x <= 0.0031308``, else ``1.055 x^(1/2.4) - 0.055``.

HDR-FLIP works on the linear images (it does its own exposure bracketing, from the reference).
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gi_bench.metrics.query import MetricInputError, MetricSpec, as_checked_array, lookup

LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])
EXPOSURE_PERCENTILE = 99.0

SSIM_SIGMA = 1.5
SSIM_TRUNCATE = 3.5
SSIM_RADIUS = int(SSIM_TRUNCATE * SSIM_SIGMA + 0.5)  # 5, the radius scipy.ndimage uses for these values
SSIM_WINDOW = 2 * SSIM_RADIUS + 1  # 11: the smallest image side SSIM accepts
SSIM_K1, SSIM_K2 = 0.01, 0.03


# --- inputs and tone mapping -------------------------------------------------------------------


def _check_view(pred, gt, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = as_checked_array("pred", pred, ndim=3)
    g = as_checked_array("gt", gt, ndim=3)
    if p.shape != g.shape:
        raise MetricInputError(f"pred and gt must have the same shape, got {list(p.shape)} and {list(g.shape)}")
    if mask is None:
        return p, g, np.ones(g.shape[:2], dtype=bool)
    m = np.asarray(mask)
    if m.dtype != np.bool_:
        raise MetricInputError(f"mask must be a bool array, got dtype {m.dtype}")
    if m.shape != g.shape[:2]:
        raise MetricInputError(f"mask must have shape {list(g.shape[:2])} (the view's [H, W]), got {list(m.shape)}")
    if not m.any():
        raise MetricInputError("mask selects no pixel: a view metric needs at least one pixel with a query")
    return p, g, m


def luminance(image: np.ndarray) -> np.ndarray:
    """Rec.709 luminance ``0.2126 R + 0.7152 G + 0.0722 B`` of a [..., 3] linear image: shape [...]."""
    return np.asarray(image, dtype=np.float64) @ LUMINANCE_WEIGHTS


def tonemap_exposure(gt, mask=None) -> float:
    """The exposure ``k`` of the fixed tone mapping, from the reference view alone (see module docstring)."""
    _, g, m = _check_view(gt, gt, mask)
    y = luminance(g[m])
    level = float(np.percentile(y, EXPOSURE_PERCENTILE))
    if level <= 0.0:
        level = float(y.max())
    return 1.0 / level if level > 0.0 else 1.0


def tonemap(image, exposure: float) -> np.ndarray:
    """``srgb_oetf(clip(exposure · image, 0, 1))``: a [H, W, 3] display-referred image in [0, 1] (float64)."""
    if not (math.isfinite(exposure) and exposure > 0):
        raise MetricInputError(f"exposure must be a positive finite number, got {exposure!r}")
    x = np.clip(np.asarray(image, dtype=np.float64) * exposure, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def _tonemapped_pair(pred, gt, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p, g, m = _check_view(pred, gt, mask)
    k = tonemap_exposure(g, m)
    return tonemap(p, k), tonemap(g, k), m


# --- PSNR and SSIM -----------------------------------------------------------------------------


def psnr_tonemapped(pred, gt, mask=None) -> float:
    """PSNR of the tone-mapped views: ``10·log10(1 / MSE)``, MSE over masked pixels and the 3 channels.

    Data range 1 (tone-mapped values lie in [0, 1]). Unit dB; range [0, +inf]; higher is better;
    ``+inf`` when the tone-mapped images agree exactly (aggregation caps it). Any size from 1×1 works.
    """
    tp, tg, m = _tonemapped_pair(pred, gt, mask)
    mse = float(np.mean((tp[m] - tg[m]) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)


def _gaussian_window() -> np.ndarray:
    offsets = np.arange(-SSIM_RADIUS, SSIM_RADIUS + 1, dtype=np.float64)
    w = np.exp(-0.5 * (offsets / SSIM_SIGMA) ** 2)
    return w / w.sum()


def _valid_filter(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Separable correlation of [H, W, C] with window ``w`` on both axes, 'valid' part only.

    Only output pixels whose whole window lies inside the image are computed, which are exactly
    the pixels SSIM averages, so no border mode is needed.
    """
    n = len(w)
    h, wd = x.shape[0] - n + 1, x.shape[1] - n + 1
    rows = sum(w[i] * x[i : i + h] for i in range(n))
    return sum(w[j] * rows[:, j : j + wd] for j in range(n))


def ssim_map(x: np.ndarray, y: np.ndarray, data_range: float = 1.0) -> np.ndarray:
    """Per-pixel SSIM (Wang et al. 2004) of two [H, W, C] images: shape [H - 10, W - 10, C].

    Gaussian window σ = 1.5 truncated at 3.5σ (11 taps), population (co)variances,
    ``C1 = (0.01·R)²``, ``C2 = (0.03·R)²`` with R = ``data_range``:

        SSIM = (2 μx μy + C1)(2 σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2))

    Output pixel (i, j) belongs to input pixel (i + 5, j + 5): the 5-pixel border, whose window
    would leave the image, is not computed.
    """
    if x.shape[0] < SSIM_WINDOW or x.shape[1] < SSIM_WINDOW:
        raise MetricInputError(
            f"SSIM needs views of at least {SSIM_WINDOW}x{SSIM_WINDOW} pixels (its Gaussian window), "
            f"got {x.shape[0]}x{x.shape[1]}; render larger views or leave SSIM out"
        )
    w = _gaussian_window()
    mx, my = _valid_filter(x, w), _valid_filter(y, w)
    vx = _valid_filter(x * x, w) - mx * mx
    vy = _valid_filter(y * y, w) - my * my
    cxy = _valid_filter(x * y, w) - mx * my
    c1, c2 = (SSIM_K1 * data_range) ** 2, (SSIM_K2 * data_range) ** 2
    return (2 * mx * my + c1) * (2 * cxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2))


def ssim_tonemapped(pred, gt, mask=None) -> float:
    """Mean SSIM of the tone-mapped views (`ssim_map`, data range 1), over channels and masked pixels.

    The mean is over pixels at least 5 pixels from the border (as in scikit-image) where ``mask`` is
    True; unmasked pixels still enter their neighbours' windows. Without a mask this equals
    ``skimage.metrics.structural_similarity(gaussian_weights=True, sigma=1.5,
    use_sample_covariance=False, data_range=1, channel_axis=-1)`` of the tone-mapped images.
    Unitless; range [-1, 1]; higher is better; views need H, W >= 11.
    """
    tp, tg, m = _tonemapped_pair(pred, gt, mask)
    s = ssim_map(tp, tg, 1.0)
    inner = m[SSIM_RADIUS:-SSIM_RADIUS, SSIM_RADIUS:-SSIM_RADIUS]
    if not inner.any():
        raise MetricInputError(
            f"mask selects no pixel at least {SSIM_RADIUS} pixels from the border: SSIM has nothing to average"
        )
    return float(s[inner].mean())


# --- HDR-FLIP ----------------------------------------------------------------------------------


def hdr_flip(pred, gt, mask=None) -> float:
    """Mean HDR-FLIP error (Andersson et al. 2021, ``flip_evaluator``, default 67 pixels per degree).

    Both linear views are divided by the reference's maximum luminance first: HDR-FLIP picks its
    exposure range from the reference and is invariant to a common scale, and this keeps very dark
    references away from its native code, which exits the process when the reference is too dark.
    The mean of the per-pixel error map is taken over masked pixels. Unitless; range [0, 1]; lower
    is better; 0 for identical views. A reference that is black everywhere scores 0 against a black
    prediction and is an error otherwise (FLIP is undefined there). Predictions that, divided by the reference's
    maximum luminance, exceed float32 range are clipped to float32's maximum (FLIP is saturated there).

    Everything the native code would crash on (empty, wrong channel count, NaN/Inf, negative values)
    raises `MetricInputError` here first.
    """
    p, g, m = _check_view(pred, gt, mask)
    scale = float(luminance(g).max())
    if scale == 0.0:
        if not p.any():
            return 0.0
        raise MetricInputError(
            "reference view is black everywhere: HDR-FLIP takes its exposure range from the reference and is "
            "undefined; drop this view or give it a light"
        )
    ref = np.ascontiguousarray(g / scale, dtype=np.float32)
    # A valid float32 prediction divided by a dim reference's scale can exceed float32 range; FLIP's error is
    # saturated long before that (the same value at 1e20 and 3e38 times the reference), so clip instead of
    # overflowing to inf (which used to refuse a valid prediction).
    test = np.ascontiguousarray(np.minimum(p / scale, np.finfo(np.float32).max), dtype=np.float32)
    import flip_evaluator  # lazy: a native extension, only needed here

    error_map, _, _ = flip_evaluator.evaluate(ref, test, "HDR", applyMagma=False, computeMeanError=False)
    error_map = np.asarray(error_map, dtype=np.float64).reshape(g.shape[:2])
    return float(error_map[m].mean())


# --- LPIPS (only with weights already on disk) --------------------------------------------------


def lpips_available() -> tuple[bool, str]:
    """Whether LPIPS can run offline: (True, "") or (False, the reason). Never downloads anything.

    Needs the ``lpips`` package (which ships its linear-layer weights) and torchvision's AlexNet
    weights already in the torch hub cache.
    """
    for module in ("lpips", "torchvision"):
        if importlib.util.find_spec(module) is None:
            return False, f"the {module!r} package is not installed (gi-bench never downloads LPIPS weights)"
    spec = importlib.util.find_spec("lpips")
    linear = Path(spec.origin).parent / "weights" / "v0.1" / "alex.pth"
    if not linear.is_file():
        return False, f"LPIPS linear weights are missing at {linear}"
    import torch.hub  # lazy: torch is heavy

    checkpoints = Path(torch.hub.get_dir()) / "checkpoints"
    if not any(checkpoints.glob("alexnet-*.pth")):
        return False, f"AlexNet weights are not in the torch hub cache {checkpoints} (gi-bench never downloads them)"
    return True, ""


class MetricUnavailableError(MetricInputError):
    """A metric that cannot run on this installation (the message says why)."""


def lpips_tonemapped(pred, gt, mask=None) -> float:
    """LPIPS (AlexNet, v0.1) of the tone-mapped views, inputs scaled to [-1, 1]. Lower is better; >= 0.

    Not pixel-wise: ``mask`` only affects the exposure. Raises `MetricUnavailableError` when
    `lpips_available` says no.
    """
    ok, reason = lpips_available()
    if not ok:
        raise MetricUnavailableError(f"LPIPS is unavailable: {reason}")
    tp, tg, _ = _tonemapped_pair(pred, gt, mask)
    import lpips  # lazy: optional dependency
    import torch

    net = lpips.LPIPS(net="alex", verbose=False)
    to_tensor = lambda a: torch.from_numpy(a.transpose(2, 0, 1)[None].astype(np.float32) * 2 - 1)  # noqa: E731
    with torch.no_grad():
        return float(net(to_tensor(tp), to_tensor(tg)).item())


IMAGE_METRICS: Mapping[str, MetricSpec] = {
    "psnr_tonemapped": MetricSpec(psnr_tonemapped, True, "dB", "PSNR after the fixed tone mapping, data range 1"),
    "ssim_tonemapped": MetricSpec(ssim_tonemapped, True, "1", "SSIM (Gaussian σ=1.5) after the fixed tone mapping"),
    "hdr_flip": MetricSpec(hdr_flip, False, "1", "mean HDR-FLIP error of the linear views, in [0, 1]"),
    "lpips": MetricSpec(lpips_tonemapped, False, "1", "LPIPS (AlexNet) after the fixed tone mapping; offline only"),
}


def get_image_metric(name: str) -> MetricSpec:
    """The registry entry of image metric ``name`` (a `UsageError` with a suggestion if unknown)."""
    return lookup(IMAGE_METRICS, name, "image")


def score_view(pred, gt, mask=None) -> tuple[dict[str, float], dict[str, str]]:
    """Every image metric of one view: ({metric: value}, {absent metric: reason}).

    SSIM is reported absent (with the reason) for views smaller than 11×11, HDR-FLIP for a black
    reference view with a non-black prediction (undefined there; so one black view cannot make a whole
    split unscorable), LPIPS when its weights are not on disk; bad inputs still raise.
    """
    _check_view(pred, gt, mask)
    values: dict[str, float] = {}
    absent: dict[str, str] = {}
    for name, spec in IMAGE_METRICS.items():
        if name == "lpips":
            ok, reason = lpips_available()
            if not ok:
                absent[name] = reason
                continue
        if name == "ssim_tonemapped" and min(np.shape(gt)[:2]) < SSIM_WINDOW:
            absent[name] = f"view smaller than the {SSIM_WINDOW}x{SSIM_WINDOW} SSIM window"
            continue
        if name == "hdr_flip" and float(luminance(np.asarray(gt, np.float64)).max()) == 0.0 and np.any(pred):
            absent[name] = "reference view is black everywhere (HDR-FLIP takes its exposure from the reference)"
            continue
        values[name] = spec.function(pred, gt, mask)
    return values, absent
