"""Aggregation: per-scene scores, the mean over scenes, infinite PSNR, noise floors, view aggregation."""

import math

import numpy as np
import pytest

from gi_bench.metrics.aggregate import (
    AGGREGATED_QUERY_METRICS,
    PSNR_CAP_DB,
    aggregate_queries,
    aggregate_views,
    mean_over_scenes,
)
from gi_bench.metrics.image import IMAGE_METRICS, score_view
from gi_bench.metrics.noise import relmse_corrected, relmse_floor
from gi_bench.metrics.query import QUERY_METRICS, MetricInputError, score_queries


def _scene(seed, m, brightness=1.0, noise=0.2):
    rng = np.random.default_rng(seed)
    gt = brightness * rng.lognormal(0.0, 1.0, size=(m, 3))
    pred = gt * rng.lognormal(0.0, noise, size=gt.shape)
    sigma = 0.02 * gt
    return pred, gt, sigma


def test_mean_is_over_scenes_not_pooled_over_queries():
    scenes = {"big_dark": _scene(0, 400, 0.1, noise=0.05), "small_bright": _scene(1, 20, 10.0, noise=0.6)}
    out = aggregate_queries(scenes, seed=0, draws=4)
    assert out["n_scenes"] == 2
    for scene_id, (pred, gt, sigma) in scenes.items():
        assert out["per_scene"][scene_id] == {**score_queries(pred, gt),
                                              "relmse_corrected": relmse_corrected(pred, gt, sigma)}
        assert list(out["per_scene"][scene_id]) == list(AGGREGATED_QUERY_METRICS)  # corrected beside relmse
    pooled = score_queries(*(np.concatenate([s[i] for s in scenes.values()]) for i in (0, 1)))
    corrected = [out["per_scene"][s]["relmse_corrected"] for s in scenes]
    assert out["mean"]["relmse_corrected"] == pytest.approx(np.mean(corrected), rel=1e-12)
    for name in QUERY_METRICS:
        per = [out["per_scene"][s][name] for s in scenes]
        assert out["mean"][name] == pytest.approx(np.mean(per), rel=1e-12)
        # the two scenes have very different sizes, so pooling would give a different number
        assert out["mean"][name] != pytest.approx(pooled[name], rel=1e-3)


def test_oracle_scores_perfectly_and_psnr_is_capped():
    scenes = {f"s{i}": (gt, gt, sigma) for i, (_, gt, sigma) in enumerate(_scene(i, 30) for i in range(3))}
    out = aggregate_queries(scenes, seed=0, draws=4)
    assert all(out["per_scene"][s]["psnr_log1p"] == math.inf for s in scenes)  # per-scene values keep inf
    assert out["mean"]["psnr_log1p"] == PSNR_CAP_DB
    assert out["n_infinite"]["psnr_log1p"] == 3
    for name in ("relmse", "smape", "log_l1", "log_rmse"):
        assert out["mean"][name] == 0.0 and out["n_infinite"][name] == 0


def test_mixed_infinite_and_finite_psnr():
    pred, gt, sigma = _scene(4, 50)
    out = aggregate_queries({"exact": (gt, gt, sigma), "off": (pred, gt, sigma)}, seed=0, draws=4)
    finite = out["per_scene"]["off"]["psnr_log1p"]
    assert math.isfinite(finite) and finite < PSNR_CAP_DB
    assert out["mean"]["psnr_log1p"] == pytest.approx((PSNR_CAP_DB + finite) / 2)
    assert out["n_infinite"]["psnr_log1p"] == 1
    # a black reference with a non-black prediction is -inf per scene and -cap in the mean
    black = np.zeros((5, 3))
    out = aggregate_queries({"black": (black + 1.0, black, black), "off": (pred, gt, sigma)}, seed=0, draws=4)
    assert out["per_scene"]["black"]["psnr_log1p"] == -math.inf
    assert out["mean"]["psnr_log1p"] == pytest.approx((-PSNR_CAP_DB + finite) / 2)


def test_noise_floors_per_scene_and_mean():
    scenes = {"a": _scene(5, 60), "b": _scene(6, 40), "c": _scene(7, 80)}
    out = aggregate_queries(scenes, seed=3, draws=4)
    for scene_id, (_, gt, sigma) in scenes.items():
        assert out["per_scene_noise_floor"][scene_id]["relmse"] == pytest.approx(relmse_floor(gt, sigma))
    for name in QUERY_METRICS:
        per = [out["per_scene_noise_floor"][s][name] for s in scenes]
        assert out["noise_floor"][name] == pytest.approx(np.mean(per), rel=1e-12)
    assert out["noise_floor_method"]["relmse"] == "closed_form"
    assert out["noise_floor_method"]["smape"] == "monte_carlo"
    assert out["noise_floor_draws"] == 4
    # each scene's floor depends on (seed, scene id) only: not on the order or the other scenes
    reordered = aggregate_queries({"c": scenes["c"], "a": scenes["a"]}, seed=3, draws=4)
    assert reordered["per_scene_noise_floor"]["a"] == out["per_scene_noise_floor"]["a"]
    other_seed = aggregate_queries(scenes, seed=4, draws=4)
    assert other_seed["per_scene_noise_floor"]["a"]["smape"] != out["per_scene_noise_floor"]["a"]["smape"]
    # the model here is far noisier than the reference: every score is worse than its floor
    for name, spec in QUERY_METRICS.items():
        if spec.higher_is_better:
            assert out["mean"][name] < out["noise_floor"][name]
        else:
            assert out["mean"][name] > out["noise_floor"][name]


def test_bad_scenes_are_named():
    pred, gt, sigma = _scene(8, 10)
    with pytest.raises(MetricInputError, match="scene 'broken'.*negative"):
        aggregate_queries({"ok": (pred, gt, sigma), "broken": (-pred, gt, sigma)}, seed=0)
    with pytest.raises(MetricInputError, match="scene 'short'.*tuple"):
        aggregate_queries({"short": (pred, gt)}, seed=0)
    with pytest.raises(MetricInputError, match="non-empty mapping"):
        aggregate_queries({}, seed=0)
    with pytest.raises(MetricInputError, match="unknown metrics"):
        mean_over_scenes({"a": {"psnr": 1.0}}, QUERY_METRICS)


def _view(seed, size=16, noise=0.2):
    rng = np.random.default_rng(seed)
    gt = rng.lognormal(0.0, 1.0, size=(size, size, 3))
    pred = np.clip(gt * (1 + noise * rng.standard_normal(gt.shape)), 0.0, None)
    return pred, gt, None


def test_aggregate_views_means_over_views_then_scenes():
    scenes = {
        "a": {"v0": _view(0), "v1": _view(1, noise=0.5), "v2": _view(2)},
        "b": {"v0": _view(3, noise=0.05)},
    }
    out = aggregate_views(scenes)
    for scene_id, views in scenes.items():
        per_view = [score_view(*v)[0] for v in views.values()]
        for name in ("psnr_tonemapped", "ssim_tonemapped", "hdr_flip"):
            expected = np.mean([scores[name] for scores in per_view])
            assert out["per_scene"][scene_id][name] == pytest.approx(expected, rel=1e-12)
    for name in out["mean"]:
        assert out["mean"][name] == pytest.approx(np.mean([out["per_scene"][s][name] for s in scenes]))
    assert set(out["mean"]) <= set(IMAGE_METRICS)
    if "lpips" not in out["mean"]:
        assert out["absent"]["lpips"]
    # an exact view: PSNR +inf, capped in its scene's mean and counted
    _, gt, _ = _view(4)
    exact = aggregate_views({"a": {"v0": (gt, gt, None), "v1": _view(5)}})
    v1 = score_view(*_view(5))[0]["psnr_tonemapped"]
    assert exact["per_scene"]["a"]["psnr_tonemapped"] == pytest.approx((PSNR_CAP_DB + v1) / 2)
    assert exact["n_infinite"]["psnr_tonemapped"] == 1
    with pytest.raises(MetricInputError, match="scene 'a' view 'v0'.*same shape"):
        aggregate_views({"a": {"v0": (gt[:8], gt, None)}})
