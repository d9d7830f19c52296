"""The ``model_numerics`` and ``metrics`` stress axes: well-formed checks, all passing on the shipped
models (or the tiny presets), able to fail on a broken model or metric, plus regression tests of the bugs found."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from gi_bench.benchmark.stress import axes_metrics, axes_models
from gi_bench.benchmark.stress.checks import Check, StressContext

ROOT = Path(__file__).resolve().parents[2]
CHECKPOINTS = [p for p in (ROOT / "checkpoints" / "lte-tiny" / "model.pt",
                           ROOT / "checkpoints" / "renderformer-tiny" / "model.pt") if p.is_file()]


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _ctx(tmp_path, models=None, paths=()) -> StressContext:
    return StressContext(profile="quick", seed=0, scratch=tmp_path, model_paths=[str(p) for p in paths],
                         _models=models)


def _well_formed(checks: list[Check], axis: str) -> None:
    assert checks
    for c in checks:
        assert isinstance(c, Check)
        assert c.axis == axis and c.case and c.subject and c.quantity
        assert isinstance(c.passed, bool) and isinstance(c.finite, bool)
        assert c.value is None or isinstance(c.value, float)
        assert c.tolerance is None or (isinstance(c.tolerance, float) and c.tolerance >= 0)
        if c.passed and c.tolerance is not None and c.value is not None:
            assert c.value <= c.tolerance
        json.dumps(c.to_dict())  # the report can hold it


def _failures(checks):
    return [(c.case, c.subject, c.value, c.note) for c in checks if not c.passed]


# ---------------------------------------------------------------------------------------------- model numerics
def test_model_numerics_quick_all_pass(tmp_path):
    t0 = time.perf_counter()
    checks = list(axes_models.AXES["model_numerics"](_ctx(tmp_path, paths=CHECKPOINTS)))
    assert time.perf_counter() - t0 < 45
    _well_formed(checks, "model_numerics")
    assert not _failures(checks), _failures(checks)
    subjects = {c.subject for c in checks}
    assert len(subjects) == (len(CHECKPOINTS) or 2)
    for subject in subjects:
        cases = {c.case for c in checks if c.subject == subject}
        for needed in ("bf16", "fp16", "N = 1", "all scene points coincident", "queries exactly on scene points",
                       "light scale 1e-4", "light scale 1e+6", "units x1e-3", "units x1e3", "offset +10000 m"):
            assert needed in cases, (subject, needed)
        assert any(c.startswith("large N") for c in cases)
    lte = [c for c in checks if "lte" in c.subject]
    if lte:  # N < patch and k > N exist only for the point embedding
        assert any("< patch" in c.case for c in lte) and any("< k" in c.case for c in lte)
        big = next(c for c in lte if c.case.startswith("large N"))
        assert "65,536" in big.case and "RSS" in big.note


def test_fallback_models_are_the_tiny_presets_in_eval_mode(tmp_path):
    models = axes_models.stress_models(_ctx(tmp_path))
    assert set(models) == {"lte-tiny-untrained", "renderformer-tiny-untrained"}
    assert all(not m.training for m in models.values())
    again = axes_models.stress_models(_ctx(tmp_path))  # fixed seed: the same weights
    a, b = (next(iter(m["lte-tiny-untrained"].parameters())) for m in (models, again))
    assert torch.equal(a, b)


class BrokenModel(nn.Module):
    """A model contract look-alike that goes wrong in one chosen way."""

    def __init__(self, mode: str):
        super().__init__()
        self.mode = mode
        self.w = nn.Parameter(torch.ones(3))

    def forward(self, scene, queries):
        out = torch.ones(queries.shape[0], 3) * self.w
        if self.mode == "nan":
            return out * math.nan
        if self.mode == "nan-in-bf16" and torch.is_autocast_enabled("cpu"):
            return out * math.nan
        if self.mode == "crash-small-n" and scene.shape[0] < 4:
            raise IndexError("index 3 is out of bounds")
        if self.mode == "units":
            return out * scene[:, :3].abs().max()  # sees absolute units
        return out


@pytest.mark.parametrize(("mode", "failing_case"), [("nan", "unstressed"), ("nan-in-bf16", "bf16"),
                                                    ("crash-small-n", "N = 1"), ("units", "units x1e3")])
def test_a_broken_model_fails(tmp_path, mode, failing_case):
    checks = list(axes_models.AXES["model_numerics"](_ctx(tmp_path, models={f"broken-{mode}": BrokenModel(mode)})))
    _well_formed(checks, "model_numerics")
    failed = [c for c in checks if not c.passed]
    assert any(c.case.startswith(failing_case) for c in failed), [(c.case, c.note) for c in checks]
    if mode == "crash-small-n":
        assert "IndexError" in next(c for c in failed if c.case == "N = 1").note
    if mode == "nan":
        assert len(checks) == 1 and not checks[0].finite  # nothing to compare against


def test_a_refusal_is_a_pass(tmp_path):
    from gi_bench.baselines.common import ModelInputError

    class Refuses(BrokenModel):
        def forward(self, scene, queries):
            if scene.shape[0] == 1:
                raise ModelInputError("scene_points needs at least 2 points")
            return super().forward(scene, queries)

    checks = list(axes_models.AXES["model_numerics"](_ctx(tmp_path, models={"refuses": Refuses("ok")})))
    one = next(c for c in checks if c.case == "N = 1")
    assert one.passed and "refused" in one.note
    assert not _failures(checks)


def test_regression_lte_autocast_quantized_query_positions():
    """Bug: `LightTransportEmbedding.decode` cast queries to the features' dtype, which is bf16/fp16 under
    torch.autocast, so query positions kept 8 (11) bits (cm at 4 m) and got the wrong neighbours."""
    from gi_bench.baselines.registry import build_model
    from gi_bench.benchmark.scaling import synthetic_scene

    torch.manual_seed(0)
    model = build_model("lte", preset="tiny").eval()
    scene, queries = synthetic_scene(600, 64, 0)
    seen = []
    original = model.decoder.forward
    model.decoder.forward = lambda a, f, q: (seen.append(q.dtype), original(a, f, q))[1]
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        model(scene, queries)
    assert seen == [torch.float32]


# ---------------------------------------------------------------------------------------------- metrics
def test_metrics_axis_quick_all_pass(tmp_path):
    checks = list(axes_metrics.AXES["metrics"](_ctx(tmp_path)))
    _well_formed(checks, "metrics")
    assert not _failures(checks), _failures(checks)
    by = {(c.case, c.subject): c for c in checks}
    assert by[("all-zero reference, pred > 0", "metric:psnr_log1p")].value == -math.inf
    assert by[("all-zero reference (aggregate_queries)", "metric:aggregate")].value == 0
    assert ("1x1 view", "metric:ssim_tonemapped") in by and ("1x1 view", "metric:psnr_tonemapped") in by
    assert all(by[("one NaN in reference", f"metric:{f}")].passed
               for f in ("score_queries", "score_view", "noise_floors", "aggregate_queries"))
    assert {c.case for c in checks} >= {"pred 3e+38", "pred 1e+30 (view, dim reference)", "relmse over 10 decades"}


def test_metrics_axis_can_fail(tmp_path, monkeypatch):
    import gi_bench.metrics as metrics

    real = metrics.score_queries
    monkeypatch.setattr(metrics, "score_queries", lambda p, g: {**real(p, g), "relmse": math.nan})
    monkeypatch.setattr(metrics, "noise_floors", lambda *a, **k: {})  # returns for a NaN reference: a failure
    checks = list(axes_metrics.AXES["metrics"](_ctx(tmp_path)))
    failed = {(c.case, c.subject) for c in checks if not c.passed}
    assert ("pred 0", "metric:relmse") in failed
    assert ("one NaN in reference", "metric:noise_floors") in failed


def test_regression_hdr_flip_refused_huge_prediction_on_dim_reference():
    """Bug: `hdr_flip` divided a valid float32 prediction by the reference's maximum luminance and refused the
    result once it left float32 range (3e38 against a reference of 1e-4 W·sr⁻¹·m⁻²), failing a whole split."""
    from gi_bench.metrics import aggregate_views, hdr_flip

    rng = np.random.default_rng(0)
    dim = rng.uniform(0.1, 5.0, (12, 12, 3)) * 1e-4
    huge = np.full(dim.shape, 3e38, dtype=np.float32)
    value = hdr_flip(huge, dim)
    assert math.isfinite(value) and 0.0 <= value <= 1.0
    assert value == pytest.approx(hdr_flip(np.full(dim.shape, 1e30, dtype=np.float32), dim))  # saturated
    assert math.isfinite(aggregate_views({"s": {"v": (huge, dim, None)}})["mean"]["hdr_flip"])
