"""View metrics: the tone mapping, PSNR and SSIM against scikit-image, HDR-FLIP against flip_evaluator."""

import importlib.util
import math

import flip_evaluator
import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from gi_bench.errors import UsageError
from gi_bench.metrics.image import (
    IMAGE_METRICS,
    MetricUnavailableError,
    get_image_metric,
    hdr_flip,
    lpips_available,
    lpips_tonemapped,
    psnr_tonemapped,
    score_view,
    ssim_tonemapped,
    tonemap,
    tonemap_exposure,
)
from gi_bench.metrics.query import MetricInputError

# Our SSIM and scikit-image's differ only in float64 summation order and border handling (ours never
# computes the border skimage crops), so they agree far below the 1e-6 the issue asks for.
SSIM_TOL = 1e-10
# HDR-FLIP runs in float32 inside flip_evaluator; scaling both views changes rounding only.
FLIP_SCALE_TOL = 1e-5


def srgb(x):
    return 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055


def _views(seed, h=24, w=20, noise=0.2):
    rng = np.random.default_rng(seed)
    gt = rng.lognormal(0.0, 1.0, size=(h, w, 3)) * np.linspace(0.2, 3.0, w)[None, :, None]
    pred = np.clip(gt * (1 + noise * rng.standard_normal(gt.shape)), 0.0, None)
    return pred, gt


def _skimage_ssim(pred, gt, **kw):
    k = tonemap_exposure(gt)
    return structural_similarity(
        tonemap(pred, k), tonemap(gt, k), gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
        data_range=1, channel_axis=-1, **kw,
    )


# --- tone mapping -------------------------------------------------------------------------------


def test_srgb_oetf_points():
    for x in [0.0, 0.001, 0.0031308, 0.01, 0.18, 0.5, 1.0]:
        assert tonemap(np.full((1, 1, 3), x), 1.0)[0, 0, 0] == pytest.approx(srgb(x), abs=1e-12)
    assert tonemap(np.full((1, 1, 3), 7.0), 1.0).max() == pytest.approx(1.0, abs=1e-15)  # clipped


def test_exposure_maps_the_reference_99th_percentile_luminance_to_one():
    rng = np.random.default_rng(0)
    gt = rng.uniform(0.0, 10.0, size=(30, 30, 3))
    y = gt @ np.array([0.2126, 0.7152, 0.0722])
    k = tonemap_exposure(gt)
    assert k == pytest.approx(1.0 / np.percentile(y, 99), rel=1e-12)
    # about 1 % of pixels have luminance above the level that maps to 1
    assert np.mean(y * k > 1.0) == pytest.approx(0.01, abs=0.002)
    # grey reference of value v: exposure 1/v
    assert tonemap_exposure(np.full((4, 4, 3), 0.25)) == pytest.approx(4.0)
    # percentile 0 (mostly black) falls back to the max; black everywhere -> 1
    sparse = np.zeros((20, 20, 3))  # one lit pixel in 400: the 99th percentile is 0
    sparse[0, 0] = 2.0
    assert tonemap_exposure(sparse) == pytest.approx(0.5)
    assert tonemap_exposure(np.zeros((3, 3, 3))) == 1.0


def test_exposure_ignores_prediction_and_masked_out_pixels():
    pred, gt = _views(1)
    base = psnr_tonemapped(pred, gt)
    assert psnr_tonemapped(pred, gt) == base
    mask = np.ones(gt.shape[:2], dtype=bool)
    mask[:, :5] = False
    bright = gt.copy()
    bright[:, :5] *= 1000.0
    assert tonemap_exposure(bright, mask) == pytest.approx(tonemap_exposure(gt, mask), rel=1e-12)
    assert psnr_tonemapped(pred, bright, mask) == pytest.approx(psnr_tonemapped(pred, gt, mask), rel=1e-12)


# --- PSNR -----------------------------------------------------------------------------------------


def test_psnr_closed_form_on_grey_views():
    gt = np.ones((8, 8, 3))  # exposure 1: tone-mapped reference is 1 everywhere
    pred = np.full((8, 8, 3), 0.5)
    expected = -20 * math.log10(1.0 - srgb(0.5))
    assert psnr_tonemapped(pred, gt) == pytest.approx(expected, rel=1e-12)
    assert psnr_tonemapped(gt, gt) == math.inf


def test_psnr_matches_skimage_on_tonemapped_views():
    pred, gt = _views(2)
    k = tonemap_exposure(gt)
    ref = peak_signal_noise_ratio(tonemap(gt, k), tonemap(pred, k), data_range=1.0)
    assert psnr_tonemapped(pred, gt) == pytest.approx(ref, rel=1e-12)


def test_psnr_mask_equals_the_cropped_view():
    pred, gt = _views(3)
    mask = np.zeros(gt.shape[:2], dtype=bool)
    mask[4:15, 2:17] = True
    junk = pred.copy()
    junk[~mask] = 1e6  # pixels without a query do not count
    assert psnr_tonemapped(junk, gt, mask) == pytest.approx(psnr_tonemapped(pred[4:15, 2:17], gt[4:15, 2:17]))


def test_single_pixel_psnr_is_defined():
    assert math.isfinite(psnr_tonemapped(np.full((1, 1, 3), 0.3), np.full((1, 1, 3), 0.6)))


# --- SSIM -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(11, 11), (16, 23), (37, 29)])
@pytest.mark.parametrize("noise", [0.05, 0.5])
def test_ssim_matches_skimage(shape, noise):
    pred, gt = _views(4, *shape, noise=noise)
    assert ssim_tonemapped(pred, gt) == pytest.approx(_skimage_ssim(pred, gt), abs=SSIM_TOL)


def test_ssim_with_mask_matches_skimage_map():
    pred, gt = _views(5, 30, 26)
    mask = np.zeros(gt.shape[:2], dtype=bool)
    mask[3:25, 8:26] = True
    interior = np.zeros_like(mask)
    interior[5:-5, 5:-5] = True
    # exposure is taken over the masked pixels in ours: give skimage the same exposure
    k = tonemap_exposure(gt, mask)
    _, full = structural_similarity(
        tonemap(pred, k), tonemap(gt, k), gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
        data_range=1, channel_axis=-1, full=True,
    )
    expected = full[mask & interior].mean()
    assert ssim_tonemapped(pred, gt, mask) == pytest.approx(expected, abs=SSIM_TOL)


def test_ssim_identical_is_one_and_drops_with_noise():
    pred, gt = _views(6, 20, 20)
    assert ssim_tonemapped(gt, gt) == pytest.approx(1.0, abs=1e-12)
    values = [ssim_tonemapped(_views(6, 20, 20, noise=n)[0], gt) for n in (0.05, 0.2, 0.8)]
    assert values[0] > values[1] > values[2]


def test_ssim_rejects_views_smaller_than_its_window():
    pred, gt = _views(7, 10, 30)
    with pytest.raises(MetricInputError, match="at least 11x11"):
        ssim_tonemapped(pred, gt)


# --- HDR-FLIP -------------------------------------------------------------------------------------


def test_flip_identical_is_zero_and_matches_flip_evaluator():
    pred, gt = _views(8, 32, 32)
    assert hdr_flip(gt, gt) == 0.0
    ours = hdr_flip(pred, gt)
    _, theirs, _ = flip_evaluator.evaluate(gt.astype(np.float32), pred.astype(np.float32), "HDR", applyMagma=False)
    assert ours > 0.0
    assert ours == pytest.approx(theirs, rel=FLIP_SCALE_TOL)


def test_flip_grows_with_noise():
    _, gt = _views(9, 32, 32)
    values = [hdr_flip(_views(9, 32, 32, noise=n)[0], gt) for n in (0.02, 0.1, 0.5)]
    assert 0.0 < values[0] < values[1] < values[2] <= 1.0


def test_flip_is_safe_on_very_dark_and_very_bright_views():
    # flip_evaluator exits the process for a reference this dark; our normalisation keeps the value
    pred, gt = _views(10, 16, 16)
    base = hdr_flip(pred, gt)
    for scale in (1e-12, 1e8):
        assert hdr_flip(pred * scale, gt * scale) == pytest.approx(base, rel=FLIP_SCALE_TOL)


def test_flip_mask_averages_the_error_map():
    pred, gt = _views(11, 24, 24)
    mask = np.zeros(gt.shape[:2], dtype=bool)
    mask[::2] = True
    error_map, _, _ = flip_evaluator.evaluate(gt.astype(np.float32), pred.astype(np.float32), "HDR", applyMagma=False)
    assert hdr_flip(pred, gt, mask) == pytest.approx(error_map[..., 0][mask].mean(), rel=FLIP_SCALE_TOL)


def test_flip_tiny_views_and_black_reference():
    value = hdr_flip(np.full((1, 1, 3), 0.2), np.full((1, 1, 3), 0.4))
    assert 0.0 < value <= 1.0
    black = np.zeros((8, 8, 3))
    assert hdr_flip(black, black) == 0.0
    with pytest.raises(MetricInputError, match="black everywhere"):
        hdr_flip(black + 0.1, black)


@pytest.mark.parametrize(
    "pred, gt, message",
    [
        (np.zeros((0, 5, 3)), np.zeros((0, 5, 3)), "empty"),  # segfaults flip_evaluator
        (np.ones((4, 4, 4)), np.ones((4, 4, 4)), r"\[H, W, 3\]"),  # silently accepted by flip_evaluator
        (np.ones((4, 4)), np.ones((4, 4)), r"\[H, W, 3\]"),
        (np.ones((4, 4, 3)), np.ones((4, 5, 3)), "same shape"),
        (np.full((4, 4, 3), np.nan), np.ones((4, 4, 3)), "NaN/Inf"),
        (-np.ones((4, 4, 3)), np.ones((4, 4, 3)), "negative"),
        (np.ones((4, 4, 3)), -np.ones((4, 4, 3)), "negative"),
        (np.ones((4, 4, 3), dtype=bool), np.ones((4, 4, 3)), "dtype"),
    ],
)
@pytest.mark.parametrize("name", ["psnr_tonemapped", "ssim_tonemapped", "hdr_flip"])
def test_bad_views_raise_in_process(name, pred, gt, message):
    with pytest.raises(ValueError, match=message) as info:
        IMAGE_METRICS[name].function(pred, gt)
    assert isinstance(info.value, UsageError) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    "mask, message",
    [
        (np.ones((12, 12)), "bool"),
        (np.ones((12, 11), dtype=bool), "shape"),
        (np.zeros((12, 12), dtype=bool), "no pixel"),
    ],
)
def test_bad_masks(mask, message):
    pred, gt = _views(12, 12, 12)
    for name in ("psnr_tonemapped", "ssim_tonemapped", "hdr_flip"):
        with pytest.raises(MetricInputError, match=message):
            IMAGE_METRICS[name].function(pred, gt, mask)


# --- LPIPS, registry, score_view -----------------------------------------------------------------


def test_lpips_absent_without_offline_weights():
    ok, reason = lpips_available()
    if importlib.util.find_spec("lpips") is None:
        assert not ok and "lpips" in reason
    if not ok:
        pred, gt = _views(13, 16, 16)
        with pytest.raises(MetricUnavailableError, match="LPIPS is unavailable"):
            lpips_tonemapped(pred, gt)
        values, absent = score_view(pred, gt)
        assert "lpips" not in values and absent["lpips"] == reason


def test_score_view_and_registry():
    pred, gt = _views(14, 16, 16)
    values, _ = score_view(pred, gt)
    assert values["psnr_tonemapped"] == psnr_tonemapped(pred, gt)
    assert values["ssim_tonemapped"] == ssim_tonemapped(pred, gt)
    assert values["hdr_flip"] == hdr_flip(pred, gt)
    small_values, absent = score_view(pred[:5, :5], gt[:5, :5])
    assert "ssim_tonemapped" not in small_values and "11x11" in absent["ssim_tonemapped"]
    assert {n for n, s in IMAGE_METRICS.items() if s.higher_is_better} == {"psnr_tonemapped", "ssim_tonemapped"}
    with pytest.raises(UsageError, match="did you mean 'hdr_flip'"):
        get_image_metric("hdrflip")


def test_regression_a_black_reference_view_reports_hdr_flip_absent_instead_of_refusing_the_split():
    from gi_bench.metrics.aggregate import aggregate_views
    from gi_bench.metrics.image import score_view

    gt = np.zeros((16, 16, 3), np.float32)
    pred = np.full((16, 16, 3), 0.5, np.float32)
    values, absent = score_view(pred, gt)
    assert "hdr_flip" in absent and "hdr_flip" not in values and "black" in absent["hdr_flip"]
    lit = np.full((16, 16, 3), 0.5, np.float32)
    agg = aggregate_views({"val_1000000": {"view_00": (pred, gt, None)}, "val_1000001": {"view_00": (lit, lit, None)}})
    assert agg["mean"]["hdr_flip"] == 0.0 and "hdr_flip" not in agg["per_scene"]["val_1000000"]
