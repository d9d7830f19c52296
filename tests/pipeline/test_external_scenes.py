"""`gi-bench render` on real USD written by others (skipped where that test data is absent).

- The USD Working Group's Mini Car Kit, referenced into a layer of our own that adds a ground plane,
  a dome and a sun (the kit has no light and no ground): queries land on the car and on the ground,
  the car's UsdPreviewSurface materials (glossy by the specification's defaults) go to the gather
  estimator, and every reference is finite and positive where lit.
- The USD Working Group's StandardShaderBall scene: a closed box whose walls are bound only for the
  `full` purpose, lit by five rect lights.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import RENDER_FAST

from gi_bench.cli import main
from gi_bench.dataset.io import read_ground_truth, read_queries

EXTERNAL = Path(__file__).resolve().parents[2].parent / "shared" / "external"
CAR_KIT = EXTERNAL / "usd-mini-car-kit" / "assets" / "vehicles" / "vehicleVariants.usda"
SHADER_BALL = EXTERNAL / "standard_shader_ball" / "standard_shader_ball_scene.usda"
GROUND_Y = -78.4  # the kit's lowest point (its stage units, Y up)

pytestmark = pytest.mark.slow


def _needs(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"external test data not found at {path}")
    return path


def _car_under_light(path: Path) -> Path:
    from pxr import Gf, Usd, UsdGeom, UsdLux

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")  # as the kit's own layers, so its units and axes apply unchanged
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    stage.DefinePrim("/World/car").GetReferences().AddReference(str(_needs(CAR_KIT)))
    ground = UsdGeom.Mesh.Define(stage, "/World/ground")
    ground.CreatePointsAttr([Gf.Vec3f(x, GROUND_Y, z) for x, z in ((-400, -400), (-400, 400), (400, 400),
                                                                    (400, -400))])
    ground.CreateFaceVertexCountsAttr([4])
    ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    UsdLux.DomeLight.Define(stage, "/World/sky").CreateIntensityAttr(1.0)
    sun = UsdLux.DistantLight.Define(stage, "/World/sun")
    sun.CreateIntensityAttr(20000.0)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-60, 30, 0))
    stage.Save()
    return path


def test_car_kit_under_a_light_gets_queries_on_the_car_and_the_ground(tmp_path):
    usd = _car_under_light(tmp_path / "car_under_light.usda")
    out = tmp_path / "car"
    assert main(["render", str(usd), "--out", str(out), "--num-queries", "2000", *RENDER_FAST,
                 "--min-spp", "16", "--target-rel-error", "0.1", "--views", "1", "--resolution", "48x32",
                 "--pt-spp", "0"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["lights"]["dome"] == 1 and meta["lights"]["distant"] == 1
    _, values = read_queries(out / "queries.parquet")
    view_rows = meta["views"][0]["queries"]
    sampled = values[: len(values) - view_rows]
    on_ground = np.abs(sampled[:, 2] - GROUND_Y) < 1e-3  # the stage's +Y is gi-bench's +Z
    assert on_ground.sum() > 100 and (~on_ground).sum() > 100, (on_ground.sum(), len(sampled))
    est = meta["references"]["estimators"]
    assert est["gather"] > 0 and est["probe"] > 0  # the car's default-roughness materials, the matte ground
    gt = read_ground_truth(out / "ground_truth.parquet")
    assert np.isfinite(gt["irradiance"]).all() and (gt["irradiance"] >= 0).all()
    assert (gt["irradiance"][: len(sampled)][on_ground].mean(axis=0) > 0).all()


def test_standard_shader_ball_renders_with_its_walls_materials(tmp_path):
    from gi_bench.usd import read_usd

    path = _needs(SHADER_BALL)
    with pytest.warns(Warning):
        scene = read_usd(path)
    walls = [m for m in scene.meshes if m.name in ("back", "right", "top", "front", "left")]
    assert len(walls) == 5
    assert all(not m.material.startswith("default") for m in walls), [m.material for m in walls]
    out = tmp_path / "ball"
    assert main(["render", str(path), "--out", str(out), "--num-queries", "1000", *RENDER_FAST,
                 "--min-spp", "16", "--target-rel-error", "0.1", "--views", "0"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["lights"]["rect"] == 5 and meta["queries"]["kept"] > 800
    gt = read_ground_truth(out / "ground_truth.parquet")
    assert np.isfinite(gt["irradiance"]).all() and gt["irradiance"].mean() > 0
