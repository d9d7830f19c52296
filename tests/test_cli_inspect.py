"""`gi-bench inspect`: reads any USD, summarises it, and reports bad files in one line."""

import subprocess
import sys
from pathlib import Path

import pytest

from gi_bench.cli import main
from gi_bench.generators import generate_scene
from gi_bench.usd import write_usd

CAR_KIT = Path(__file__).resolve().parents[1].parent / "shared" / "external" / "usd-mini-car-kit"


def test_inspect_generated_scene_validates(tmp_path, capsys):
    scene = generate_scene("tiny", 0, 0)
    path = tmp_path / "scene.usdc"
    write_usd(scene, path, provenance={"preset": "tiny"})
    assert main(["inspect", str(path), "--validate"]) == 0
    out = capsys.readouterr().out
    assert f"triangles  {scene.num_triangles}" in out
    assert "validation 0 error(s)" in out


def test_inspect_third_party_asset_lists_warnings(capsys):
    if not CAR_KIT.exists():
        pytest.skip("shared/external is not beside this checkout")
    assert main(["inspect", str(CAR_KIT / "assets" / "vehicles" / "vehicleVariants.usda")]) == 0
    out = capsys.readouterr().out
    assert "triangles  1988" in out and "declares metersPerUnit 0.0254" in out


@pytest.mark.parametrize("content", [None, b"", b"#usda 1.0\n(\n def Xform ", b"\x00garbage" * 10])
def test_inspect_bad_files_fail_in_one_line(tmp_path, content):
    path = tmp_path / "bad.usda"
    if content is not None:
        path.write_bytes(content)
    proc = subprocess.run([sys.executable, "-m", "gi_bench.cli", "inspect", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gi-bench: error: cannot read"), proc.stderr
    assert "Traceback" not in proc.stderr
