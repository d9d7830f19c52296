"""Memory-scaling measurement: one fresh subprocess per point, OOM marked instead of crashing the sweep."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from gi_bench.benchmark.scaling import ScalingSpec, measure, sweep, synthetic_scene  # noqa: E402


def test_synthetic_scene_is_seeded_and_shaped():
    a, qa = synthetic_scene(500, 64, seed=3)
    b, qb = synthetic_scene(500, 64, seed=3)
    assert a.shape == (500, 12) and qa.shape == (64, 9) and a.dtype == torch.float32
    assert torch.equal(a, b) and torch.equal(qa, qb)
    assert not torch.equal(a, synthetic_scene(500, 64, seed=4)[0])
    assert torch.allclose(a[:, 3:6].norm(dim=1), torch.ones(500))
    assert (a[:, 9:12] >= 0).all() and (a[:, 9:12] > 0).any()


def test_measure_one_point_in_a_subprocess():
    point = measure(ScalingSpec("constant", primitives=2000, queries=256, threads=1))
    assert point.status == "ok", point.message
    assert point.peak_bytes is not None and point.peak_bytes >= 0 and point.seconds > 0
    assert point.baseline_bytes > 50 * 2**20  # the child imported torch: its RSS before the call
    assert point.parameters >= 1 and point.info["threads"] == 1


def test_training_step_of_a_real_model_needs_more_than_inference():
    spec = dict(model="renderformer", preset="tiny", primitives=1024, queries=256, threads=1,
                config_overrides={"attention": "math"})
    infer = measure(ScalingSpec(mode="infer", **spec))
    train = measure(ScalingSpec(mode="train", **spec))
    assert infer.status == train.status == "ok", (infer.message, train.message)
    assert infer.info["attention"] == "math"
    assert train.peak_bytes > infer.peak_bytes > 0


def test_out_of_memory_is_marked_and_the_sweep_goes_on():
    # a limit below the RSS of a Python process with torch imported: the child is killed
    small = [ScalingSpec("constant", primitives=n, queries=64) for n in (100, 200)]
    other = ScalingSpec("constant", primitives=100, queries=64, mode="train")
    points = sweep([*small, other], limit_bytes=20 * 2**20)
    assert [p.status for p in points] == ["oom", "skipped", "oom"]
    assert "limit" in points[0].message and "ran out of memory" in points[1].message


def test_bad_spec_is_refused():
    with pytest.raises(ValueError, match="mode must be one of"):
        measure(ScalingSpec("constant", primitives=10, mode="fit"))
