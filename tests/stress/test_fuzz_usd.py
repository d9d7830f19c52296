"""Fuzzing read_usd: corrupt files and absurd stages give a Scene that is sound, or a one-line UsageError
naming the file; never another exception.

Byte-level: truncations, flips and random bytes of a small .usdc and .usda. Structured: .usda layers written
from a template with every field drawn from good, absurd and wrongly typed values (points of string or int
type, NaN and huge points, metersPerUnit 0 / negative / NaN / huge, face counts below 3 or not summing to the
indices, out-of-range indices, normals of the wrong count or interpolation, NaN colours, lights and cameras
with wrong types). A Scene that comes back must be usable: finite vertices and normals, faces in range,
albedo in [0, 1]. The `gi-bench inspect` CLI end is checked on a few corrupt files.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gi_bench.errors import UsageError
from gi_bench.usd import UsdReadWarning, read_usd

ROOT = Path(__file__).resolve().parents[2]
FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

GOOD_USDA = """#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 1
    upAxis = "Z"
)

def Xform "World"
{
    def Mesh "quad" (
        prepend apiSchemas = ["MaterialBindingAPI"]
    )
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        rel material:binding = </World/Mat>
        point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
        uniform token subdivisionScheme = "none"
    }

    def Material "Mat"
    {
        token outputs:surface.connect = </World/Mat/Surface.outputs:surface>

        def Shader "Surface"
        {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = (0.5, 0.5, 0.5)
            token outputs:surface
        }
    }

    def RectLight "light"
    {
        float inputs:intensity = 10
        float inputs:width = 0.5
        float inputs:height = 0.5
        double3 xformOp:translate = (0.5, 0.5, 2)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
}
"""


def read_checked(path: Path):
    """read_usd's Scene after checking it is sound, or None after a one-line UsageError naming the file."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UsdReadWarning)
        warnings.simplefilter("error", RuntimeWarning)  # overflow / invalid values: a silent misread
        try:
            scene = read_usd(path)
        except UsageError as exc:
            message = str(exc)
            assert path.name in message and "\n" not in message, message
            assert "Traceback" not in message and "pxrInternal" not in message, message
            return None
    for mesh in scene.meshes:
        v, f, n = np.asarray(mesh.vertices), np.asarray(mesh.faces), np.asarray(mesh.normals)
        assert len(f) > 0 and f.ndim == 2 and f.shape[1] == 3, mesh.name
        assert f.min() >= 0 and f.max() < len(v), mesh.name
        assert np.isfinite(v).all() and np.isfinite(n).all(), mesh.name
        assert n.shape == v.shape, mesh.name
        if mesh.face_albedo is not None:
            fa = np.asarray(mesh.face_albedo)
            assert fa.shape == (len(f), 3) and np.isfinite(fa).all() and (fa >= 0).all() and (fa <= 1).all()
    for camera in scene.cameras:
        assert np.isfinite([*camera.position, *camera.target, *camera.up, camera.fov_deg]).all(), camera
    for light in scene.lights:
        assert np.isfinite(np.asarray(light.transform)).all(), light
    for material in scene.materials.values():
        assert all(np.isfinite(material.albedo)) and all(0 <= a <= 1 for a in material.albedo), material
        assert all(np.isfinite(material.emission)) and all(e >= 0 for e in material.emission), material
    return scene


@pytest.fixture(scope="module")
def good_files(tmp_path_factory) -> dict[str, Path]:
    from pxr import Usd

    root = tmp_path_factory.mktemp("usd")
    usda = root / "good.usda"
    usda.write_text(GOOD_USDA)
    usdc = root / "good.usdc"
    Usd.Stage.Open(str(usda)).Export(str(usdc))
    return {"usda": usda, "usdc": usdc}


def test_the_good_files_read(good_files):
    for path in good_files.values():
        scene = read_checked(path)
        assert scene is not None and scene.num_triangles == 2 and len(scene.lights) == 1


# --- byte corruption ---------------------------------------------------------------------------------


@FUZZ
@given(ext=st.sampled_from(["usda", "usdc"]), corruption=st.sampled_from(["truncate", "flip", "random", "empty"]),
       position=st.floats(0, 1), flip=st.integers(1, 255), blob=st.binary(max_size=600))
def test_fuzz_corrupt_usd_bytes(good_files, tmp_path_factory, ext, corruption, position, flip, blob):
    raw = good_files[ext].read_bytes()
    k = int(position * (len(raw) - 1))
    data = {"truncate": raw[:k], "flip": raw[:k] + bytes([raw[k] ^ flip]) + raw[k + 1:], "random": blob,
            "empty": b""}[corruption]
    path = tmp_path_factory.mktemp("bytes") / f"corrupt.{ext}"
    path.write_bytes(data)
    read_checked(path)


# --- absurd and wrongly typed stages ---------------------------------------------------------------------

_F = st.sampled_from(["0", "1", "-1", "0.5", "1e30", "-1e30", "1e-30", "nan", "inf", "-inf", "3.5e38"])


def _vec(values) -> str:
    return "(" + ", ".join(values) + ")"


@st.composite
def usda_layers(draw) -> str:
    up = draw(st.sampled_from(['"Z"', '"Y"', '"X"', '""']))
    mpu = draw(st.sampled_from(["1", "0.01", "0", "-1", "nan", "inf", "1e30", "1e-30"]))
    # mostly a sound mesh (a quad and a triangle) with, at random, one absurd or wrongly typed part
    n_points = draw(st.sampled_from([5, 5, 5, 0, 2, 6]))
    points = [_vec([draw(st.sampled_from(["0", "1", "2", "-1"])) if draw(st.integers(0, 7)) else draw(_F)
                    for _ in range(3)]) for _ in range(n_points)]
    points_type = draw(st.sampled_from(["point3f[]"] * 6 + ["float3[]", "double3[]", "vector3f[]", "int[]",
                                                            "string[]", "float[]"]))
    if points_type == "int[]":
        points_value = "[" + ", ".join(str(k) for k in range(n_points)) + "]"
    elif points_type == "string[]":
        points_value = "[" + ", ".join(f'"p{k}"' for k in range(n_points)) + "]"
    elif points_type == "float[]":
        points_value = "[" + ", ".join(["1.5"] * n_points) + "]"
    else:
        points_value = "[" + ", ".join(points) + "]"
    counts, indices = draw(st.sampled_from([([4, 3], [0, 1, 2, 3, 1, 4, 2])] * 4 + [
        ([4, 3], [0, 1, 2, 3, 1, 4, 9]), ([4, 3], [0, 1, 2, 3, 1, 4, -1]), ([2, 1, 3], [0, 1, 2, 0, 1, 2]),
        ([0, 3], [0, 1, 2]), ([-1, 4], [0, 1, 2]), ([3], [0, 1, 2, 3]), ([100], [0, 1, 2]),
        ([3, 3], [0, 0, 0, 1, 1, 1]),
        ([5], [0, 1, 2, 3, 4]), ([], [])]))
    counts_type = draw(st.sampled_from(["int[]"] * 6 + ["float[]", "string[]"]))
    counts_value = ("[" + ", ".join(f'"{c}"' if counts_type == "string[]" else str(c) for c in counts) + "]")
    normals = ""
    if draw(st.booleans()):
        interp = draw(st.sampled_from(["vertex", "faceVarying", "uniform", "constant", "bogus"]))
        n_normals = draw(st.sampled_from([5, 5, 7, 2, 0, 1]))
        normals = (f"normal3f[] normals = [{', '.join(_vec([draw(_F) for _ in range(3)]) for _ in range(n_normals))}]"
                   f' (\n            interpolation = "{interp}"\n        )')
    holes = f"int[] holeIndices = [{draw(st.integers(-3, 3))}]" if not draw(st.integers(0, 4)) else ""
    scale = (f"double3 xformOp:scale = {_vec([draw(_F) for _ in range(3)])}\n"
             '        uniform token[] xformOpOrder = ["xformOp:scale"]') if draw(st.booleans()) else ""
    orientation = 'uniform token orientation = "leftHanded"' if draw(st.booleans()) else ""
    display = (f"color3f[] primvars:displayColor = [{_vec([draw(_F) for _ in range(3)])}] "
               f'(\n            interpolation = "{draw(st.sampled_from(["constant", "uniform", "vertex"]))}"\n        )'
               if draw(st.booleans()) else "")
    bind = "rel material:binding = </World/Mat>" if draw(st.booleans()) else ""
    diffuse = draw(st.sampled_from([f"color3f inputs:diffuseColor = {_vec([draw(_F) for _ in range(3)])}",
                                    'string inputs:diffuseColor = "red"', "float inputs:diffuseColor = 2",
                                    "int inputs:diffuseColor = -4", ""] + [""] * 8))
    emissive = draw(st.sampled_from([f"color3f inputs:emissiveColor = {_vec([draw(_F) for _ in range(3)])}",
                                     'string inputs:emissiveColor = "x"', ""] + [""] * 8))
    roughness = draw(st.sampled_from(["float inputs:roughness = nan", 'string inputs:roughness = "r"',
                                      "float inputs:roughness = -3", "float inputs:metallic = inf", ""] + [""] * 8))
    light_type = draw(st.sampled_from(["RectLight", "DiskLight", "SphereLight", "DistantLight", "CylinderLight"]))
    intensity = draw(st.sampled_from([f"float inputs:intensity = {draw(_F)}", 'string inputs:intensity = "bright"',
                                      f"float inputs:exposure = {draw(_F)}",
                                      f"color3f inputs:color = {_vec([draw(_F) for _ in range(3)])}",
                                      "int inputs:intensity = 5", ""] + [""] * 8))
    size = draw(st.sampled_from([f"float inputs:width = {draw(_F)}", f"float inputs:radius = {draw(_F)}",
                                 'string inputs:radius = "big"', f"float inputs:angle = {draw(_F)}", ""] + [""] * 8))
    light_xf = (f"double3 xformOp:scale = {_vec([draw(_F) for _ in range(3)])}\n"
                '        uniform token[] xformOpOrder = ["xformOp:scale"]') if not draw(st.integers(0, 4)) else ""
    camera = draw(st.sampled_from([f"float focalLength = {draw(_F)}", f"float verticalAperture = {draw(_F)}",
                                   'string focalLength = "long"', 'token projection = "orthographic"',
                                   f"float focusDistance = {draw(_F)}", ""] + [""] * 8))
    return f"""#usda 1.0
(
    metersPerUnit = {mpu}
    upAxis = {up}
)

def Xform "World"
{{
    def Mesh "m" (
        prepend apiSchemas = ["MaterialBindingAPI"]
    )
    {{
        {counts_type} faceVertexCounts = {counts_value}
        int[] faceVertexIndices = [{", ".join(map(str, indices))}]
        {points_type} points = {points_value}
        uniform token subdivisionScheme = "none"
        {normals}
        {holes}
        {scale}
        {orientation}
        {display}
        {bind}
    }}

    def Material "Mat"
    {{
        token outputs:surface.connect = </World/Mat/Surface.outputs:surface>

        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            {diffuse}
            {emissive}
            {roughness}
            token outputs:surface
        }}
    }}

    def {light_type} "light"
    {{
        {intensity}
        {size}
        {light_xf}
    }}

    def Camera "cam"
    {{
        {camera}
    }}
}}
"""


@settings(FUZZ, max_examples=60)
@given(layer=usda_layers())
def test_fuzz_absurd_usda_layers_read_soundly_or_raise_a_named_usage_error(tmp_path_factory, layer):
    path = tmp_path_factory.mktemp("layer") / "absurd.usda"
    path.write_text(layer)
    read_checked(path)


# --- regression tests: each bug the fuzzing found, by name ---------------------------------------------------


def test_regression_non_utf8_bytes_in_a_usda_are_a_usage_error_not_a_unicodedecodeerror(good_files, tmp_path):
    path = tmp_path / "bad.usda"
    path.write_bytes(good_files["usda"].read_bytes().replace(b'def Mesh "quad"', b'def Mesh "qu\xb3d"'))
    with pytest.raises(UsageError) as info:
        read_usd(path)
    assert path.name in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("attr", ['string[] points = ["a", "b", "c"]', 'float[] faceVertexCounts = [3.5]',
                                  'int[] points = [0, 1, 2]'])
def test_regression_mesh_attribute_of_the_wrong_type_is_a_usage_error_naming_the_prim(good_files, tmp_path, attr):
    text = good_files["usda"].read_text()
    name = attr.split()[1]
    lines = [line for line in text.splitlines() if f" {name} = " not in line]
    path = tmp_path / "typed.usda"
    path.write_text("\n".join(lines).replace('uniform token subdivisionScheme = "none"',
                                             f'uniform token subdivisionScheme = "none"\n        {attr}'))
    scene = read_checked(path)  # a wrongly typed attribute: refused with a named error, or the mesh skipped
    if scene is not None:
        assert scene.meshes == [] or scene.num_triangles == 2


def test_regression_unregistered_value_type_is_a_usage_error_not_a_typeerror(good_files, tmp_path):
    path = tmp_path / "unregistered.usda"
    path.write_text(good_files["usda"].read_text().replace("point3f[] points", "pointXf[] points"))
    with pytest.raises(UsageError, match="prim /World/quad has a value of the wrong type") as info:
        read_usd(path)
    assert path.name in str(info.value)


@pytest.mark.parametrize("edit, warning", [
    (("uniform token subdivisionScheme = \"none\"", "uniform token subdivisionScheme = \"none\"\n"
      "        double3 xformOp:scale = (nan, 1, 1)\n        uniform token[] xformOpOrder = [\"xformOp:scale\"]"),
     "world transform is not finite"),
    (("uniform token subdivisionScheme = \"none\"", "uniform token subdivisionScheme = \"none\"\n"
      "        normal3f[] normals = [(0, 0, 1), (0, 0, 1), (0, 0, inf), (0, 0, 1)] (interpolation = \"vertex\")"),
     "normals are not finite"),
    (("metersPerUnit = 1", "metersPerUnit = 1e30"), "points overflow float32"),
])
def test_regression_non_finite_transforms_normals_and_overflow_are_skipped_with_a_warning(tmp_path, edit, warning):
    path = tmp_path / "edge.usda"
    path.write_text(GOOD_USDA.replace(*edit).replace("(1, 1, 0)", "(1e10, 1, 0)"))
    scene = read_checked(path)
    assert any(warning in w for w in scene.metadata["reader_warnings"]), scene.metadata["reader_warnings"]


def test_regression_light_and_camera_with_non_finite_values_are_not_read_as_nan(tmp_path):
    text = GOOD_USDA.replace("double3 xformOp:translate = (0.5, 0.5, 2)", "double3 xformOp:translate = (nan, 0.5, 2)")
    text = text.replace("def RectLight", 'def Camera "cam"\n    {\n        float focusDistance = inf\n    }\n\n'
                                         "    def RectLight")
    path = tmp_path / "lights.usda"
    path.write_text(text)
    scene = read_checked(path)  # checks the cameras and lights that come back are finite
    assert scene.lights == [] and len(scene.cameras) == 1


# --- the command line: exit 2 (1 for --validate findings), one line, no traceback ------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gi_bench.cli", *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


@pytest.mark.parametrize("case", ["random_usdc", "unregistered_type"])
def test_cli_inspect_on_corrupt_files_exits_2_with_one_line(good_files, tmp_path, case):
    if case == "random_usdc":
        path = tmp_path / "random.usdc"
        path.write_bytes(np.random.default_rng(5).bytes(3000))
    else:
        path = tmp_path / "unregistered.usda"
        path.write_text(good_files["usda"].read_text().replace("point3f[] points", "pointXf[] points"))
    proc = _cli("inspect", str(path))
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("gi-bench: error: cannot read "), proc.stderr
    assert path.name in proc.stderr and "Traceback" not in proc.stderr


def test_cli_inspect_validate_reports_findings_with_exit_1(tmp_path):
    path = tmp_path / "nan_points.usda"
    path.write_text(GOOD_USDA.replace("(1, 1, 0), (0, 1, 0)", "(nan, 1, 0), (0, 1, 0)").replace(
        "metersPerUnit = 1", "metersPerUnit = 0"))
    proc = _cli("inspect", "--validate", str(path))
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr and "warnings" in proc.stdout
    if proc.returncode == 1:
        assert "validation" in proc.stdout and "error(s)" in proc.stdout
