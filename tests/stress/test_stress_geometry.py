"""The degenerate-geometry stress axis: every defect is repaired, rejected or harmless, and the axis can fail."""

from __future__ import annotations

from pathlib import Path

import pytest

from gi_bench.benchmark.stress.axes_geometry import VARIANTS, degenerate_geometry
from gi_bench.benchmark.stress.checks import StressContext


def _run(tmp_path: Path):
    return list(degenerate_geometry(StressContext(profile="quick", seed=0, scratch=tmp_path)))


def test_every_degenerate_variant_passes_its_checks(tmp_path):
    checks = _run(tmp_path)
    assert {c.case.split(" / ")[0] for c in checks} == set(VARIANTS)
    failed = [(c.case, c.quantity, c.value, c.note) for c in checks if not c.passed]
    assert failed == []
    assert all(c.finite for c in checks if c.value is not None)
    agreement = [c for c in checks if c.quantity.startswith("fraction of kept queries")]
    assert len(agreement) == 4  # zero_area, sliver, duplicate_vertices, coincident_faces


def test_the_axis_fails_when_black_references_from_a_flipped_face_get_through(tmp_path, monkeypatch):
    import numpy as np

    import gi_bench.render.void as void

    monkeypatch.setattr(void, "faces_void", lambda scene, p, n, rays=32: np.zeros(len(p), bool))
    checks = _run(tmp_path)
    failed = {(c.case, c.quantity) for c in checks if not c.passed}
    assert ("flipped_floor / sampled queries", "kept queries with an all-zero reference") in failed
    assert ("flipped_floor / sampled queries", "kept floor queries whose normal points out of the room") in failed


def test_zero_area_faces_are_dropped_by_the_conversion_and_a_sliver_is_kept(tmp_path):
    from gi_bench.benchmark.stress.axes_geometry import write_room_usd
    from gi_bench.render.mitsuba_scene import ConversionWarning, to_mitsuba
    from gi_bench.usd import read_usd

    with pytest.warns(ConversionWarning, match="dropped 2 degenerate face"):
        converted = to_mitsuba(read_usd(write_room_usd(tmp_path / "zero.usda", "zero_area")))
    assert converted.stats["triangles_dropped_degenerate"] == 2
    # a 1e-7 m wide sliver has a real (tiny) area: kept, and harmless (the agreement checks above)
    converted = to_mitsuba(read_usd(write_room_usd(tmp_path / "sliver.usda", "sliver")))
    assert converted.stats["triangles_dropped_degenerate"] == 0
