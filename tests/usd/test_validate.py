"""validate_stage: runs pxr.UsdValidation's validators and reports errors of broken stages."""

from __future__ import annotations

import pytest
from pxr import Sdf, Usd, UsdGeom, UsdShade

from gi_bench.errors import UsageError
from gi_bench.usd import run_validators, validate_stage


def _good_stage(path) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, "/World/tri")
    mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    mesh.CreateExtentAttr([(0, 0, 0), (1, 1, 0)])
    UsdShade.Material.Define(stage, "/World/mat")
    return stage


def test_a_valid_stage_has_no_errors(tmp_path):
    stage = _good_stage(tmp_path / "ok.usda")
    mesh = stage.GetPrimAtPath("/World/tri")
    UsdShade.MaterialBindingAPI.Apply(mesh).Bind(UsdShade.Material(stage.GetPrimAtPath("/World/mat")))
    stage.Save()
    assert validate_stage(tmp_path / "ok.usda") == []


def test_binding_without_the_binding_api_is_an_error(tmp_path):
    stage = _good_stage(tmp_path / "nobinding.usda")
    # author the relationship by hand, without applying MaterialBindingAPI
    stage.GetPrimAtPath("/World/tri").CreateRelationship("material:binding").SetTargets([Sdf.Path("/World/mat")])
    stage.Save()
    errors = validate_stage(tmp_path / "nobinding.usda")
    assert any("MaterialBindingAPI" in e and "/World/tri" in e for e in errors), errors


def test_missing_stage_metadata_is_an_error(tmp_path):
    path = tmp_path / "nometa.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/World")
    stage.Save()
    errors = validate_stage(path)
    text = "\n".join(errors)
    assert "upAxis" in text and "metersPerUnit" in text and "defaultPrim" in text, errors
    found = run_validators(path)
    assert {m.severity for m in found} >= {"error"}
    assert all(m.validator and m.name for m in found)


def test_validating_a_missing_file_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="no such file"):
        validate_stage(tmp_path / "absent.usda")
