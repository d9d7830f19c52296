"""The reader warns when a referenced layer declares other units or up axis than the stage."""

import warnings

from pxr import Usd, UsdGeom

from gi_bench.usd import UsdReadWarning, read_usd


def _cube_layer(path, mpu, up):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    UsdGeom.SetStageUpAxis(stage, up)
    root = UsdGeom.Xform.Define(stage, "/Asset")
    mesh = UsdGeom.Mesh.Define(stage, "/Asset/Quad")
    mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    stage.SetDefaultPrim(root.GetPrim())
    stage.Save()


def _root(path, asset):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    prim = stage.DefinePrim("/World", "Xform")
    prim.GetReferences().AddReference(str(asset))
    stage.SetDefaultPrim(prim)
    stage.Save()


def test_mismatched_referenced_layer_is_reported(tmp_path):
    _cube_layer(tmp_path / "inches.usda", 0.0254, UsdGeom.Tokens.y)
    _root(tmp_path / "root.usda", tmp_path / "inches.usda")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = read_usd(tmp_path / "root.usda")
    texts = [str(w.message) for w in caught if issubclass(w.category, UsdReadWarning)]
    assert any("inches.usda declares metersPerUnit 0.0254" in t for t in texts)
    assert any("inches.usda declares upAxis Y" in t for t in texts)
    assert scene.num_triangles == 2


def test_matching_referenced_layer_is_quiet(tmp_path):
    _cube_layer(tmp_path / "metres.usda", 1.0, UsdGeom.Tokens.z)
    _root(tmp_path / "root.usda", tmp_path / "metres.usda")
    scene = read_usd(tmp_path / "root.usda")
    assert not any("declares" in w for w in scene.metadata.get("reader_warnings", []))
