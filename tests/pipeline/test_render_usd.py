"""`gi-bench render SCENE.usd --out DIR`: one scene folder with ground truth from any USD stage."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.cli import GI, RENDER_FAST
from helpers.scenes import ROOM, WALL_ALBEDO, write_box_room

from gi_bench.cli import main
from gi_bench.dataset.io import read_ground_truth, read_queries, read_scene_points
from gi_bench.dataset.schema import GROUND_TRUTH_COLUMNS, NOT_A_VIEW, QUERY_FILE_COLUMNS, SCENE_POINT_COLUMNS
from gi_bench.errors import UsageError
from gi_bench.pipeline.render_usd import RenderConfig, RenderedSceneMeta, read_query_file

FILES = {"scene.usdc", "scene_points.parquet", "queries.parquet", "ground_truth.parquet", "meta.json", "run.json"}
ONE_VIEW = ["--views", "1", "--resolution", "32x24", "--pt-spp", "4"]

# The box room of the frame test (ROOM, WALL_ALBEDO, write_box_room): tests/helpers/scenes.py.


# Physical points in the room (Z up, metres) with their normals, on every wall.
ROOM_QUERIES = np.array([
    [1.0, 1.0, 0.0, 0, 0, 1], [2.0, 1.5, 0.0, 0, 0, 1], [3.2, 2.4, 0.0, 0, 0, 1], [0.4, 2.7, 0.0, 0, 0, 1],
    [0.0, 1.5, 1.2, 1, 0, 0], [4.0, 0.7, 0.6, -1, 0, 0], [2.5, 0.0, 1.8, 0, 1, 0], [1.5, 3.0, 0.9, 0, -1, 0],
    [1.0, 1.0, 2.5, 0, 0, -1], [3.5, 2.5, 2.5, 0, 0, -1],
], np.float64)


def write_queries_file(path: Path, rows: np.ndarray = ROOM_QUERIES, **extra) -> Path:
    cols = {name: pa.array(rows[:, k].astype(np.float32)) for k, name in enumerate(("x", "y", "z", "nx", "ny", "nz"))}
    cols.update({k: (v if isinstance(v, pa.Array) else pa.array(v)) for k, v in extra.items()})
    pq.write_table(pa.table(cols), path)
    return path


@pytest.fixture(scope="module")
def room_usd(tmp_path_factory) -> Path:
    return write_box_room(tmp_path_factory.mktemp("room") / "room_zup.usda")


@pytest.fixture(scope="module")
def tiny_usd(tmp_path_factory) -> Path:
    from gi_bench.generators import generate_scene
    from gi_bench.usd import write_usd

    path = tmp_path_factory.mktemp("tiny") / "tiny.usdc"
    write_usd(generate_scene("tiny", 0, 0), path, {"preset": "tiny", "seed": 0, "scene_index": 0})
    return path


def _meta(out: Path) -> dict:
    return json.loads((out / "meta.json").read_text())


def _fails(capsys, argv: list[str]) -> str:
    """Run the CLI in process; it must exit 2 with one stderr line and no traceback."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gi-bench: error: "), err
    assert "Traceback" not in err
    return lines[0]


# --- a generated scene end to end --------------------------------------------------------------


def test_render_generated_scene_writes_a_consistent_folder(tiny_usd, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([*GI, "render", str(tiny_usd), "--out", str(out), "--num-queries", "2000", *RENDER_FAST[:-2],
                           *ONE_VIEW], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "rendered" in proc.stdout and "1 view(s)" in proc.stdout and "Traceback" not in proc.stderr
    assert {p.name for p in out.iterdir()} == FILES | {"views"}
    assert sorted(p.name for p in (out / "views").iterdir()) == ["view_00.exr", "view_00.json", "view_00.png",
                                                                 "view_00_pt.exr", "view_00_pt.png"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no scratch left beside DIR

    # data contract: column names, order and dtypes
    assert pq.read_schema(out / "scene_points.parquet").names == list(SCENE_POINT_COLUMNS)
    assert pq.read_schema(out / "queries.parquet").names == list(QUERY_FILE_COLUMNS)
    assert pq.read_schema(out / "ground_truth.parquet").names == list(GROUND_TRUTH_COLUMNS)
    points = read_scene_points(out / "scene_points.parquet")
    qid, queries = read_queries(out / "queries.parquet")
    gt = read_ground_truth(out / "ground_truth.parquet")
    assert points.shape == (500, 12) and queries.dtype == np.float32
    assert np.array_equal(qid, gt["query_id"]) and qid.dtype == np.uint32
    assert np.isfinite(gt["irradiance"]).all() and (gt["irradiance"] >= 0).all()
    assert np.isfinite(gt["stderr"]).all() and (gt["stderr"] >= 0).all()
    assert (gt["spp"] >= 32).all() and (gt["spp"] <= 64).all()
    assert gt["irradiance"].mean() > 0
    np.testing.assert_allclose(np.linalg.norm(queries[:, 3:6], axis=1), 1.0, atol=1e-5)

    meta = _meta(out)
    loaded = RenderedSceneMeta.from_json((out / "meta.json").read_text())
    assert loaded.scene_points.count == 500
    refs = meta["references"]
    assert meta["queries"]["count"] == refs["queries_in"] == 2000
    # the view's pixels follow the sampled queries, ids continuing, each with its pixel
    table = pq.read_table(out / "queries.parquet")
    view_id, px, py = (table.column(c).to_numpy() for c in ("view_id", "px", "py"))
    surface = view_id == NOT_A_VIEW
    assert meta["queries"]["kept"] == refs["queries_kept"] == int(surface.sum())
    n_surface = int(surface.sum())
    assert surface[:n_surface].all() and not surface[n_surface:].any() and (view_id[~surface] == 0).all()
    assert int(qid[~surface].min()) > int(qid[surface].max()) and len(np.unique(qid)) == len(qid)
    assert (px[~surface] >= 0).all() and (px[~surface] < 32).all() and (py[~surface] >= 0).all()
    assert (py[~surface] < 24).all() and (px[surface] == NOT_A_VIEW).all()
    assert len(set(zip(px[~surface].tolist(), py[~surface].tolist(), strict=True))) == int((~surface).sum())
    view = meta["views"][0]
    assert view["view_id"] == "view_00" and view["queries"] == int((~surface).sum()) > 0.3 * 32 * 24
    assert view["pixels"] == 32 * 24 and view["path_traced"] and view["pt_spp"] == 4
    assert "path_traced_s" in json.dumps(json.loads((out / "run.json").read_text())["views"])
    assert refs["queries_in"] - refs["queries_kept"] == sum(refs["dropped"].values())
    assert meta["queries"]["drawn"] == 2000 + meta["queries"]["rejected"]
    sp = meta["scene_points"]
    assert sp["drawn"] == sp["count"] + sp["rejected"] and sp["on_meshes"] + sp["on_lights"] == sp["count"]
    assert meta["triangles"] > 0 and meta["meshes"] > 0 and sum(meta["lights"].values()) > 0
    assert meta["reader_warnings"] == [] and meta["source"]["path"] == str(tiny_usd.absolute())
    for name, rec in meta["files"].items():
        assert (out / name).stat().st_size == rec["bytes"]
    assert "wall_s" in json.loads((out / "run.json").read_text()) and "wall_s" not in json.dumps(meta)

    # scene.usdc is the scene as read, with provenance naming the source
    from pxr import Sdf

    from gi_bench.usd import read_usd

    layer = Sdf.Layer.FindOrOpen(str(out / "scene.usdc"))
    provenance = json.loads(layer.customLayerData["gibench:provenance"])
    assert provenance["source_sha256"] == meta["source"]["sha256"]
    assert provenance["settings"]["num_queries"] == 2000 and "gi_bench_version" in provenance
    assert read_usd(out / "scene.usdc").num_triangles == meta["triangles"]


# --- frame and units ---------------------------------------------------------------------------


def test_y_up_centimetres_gives_the_same_irradiance(tmp_path, capsys):
    queries = write_queries_file(tmp_path / "queries.parquet")  # canonical frame: the same file for both
    results = {}
    # Different seeds, so that the two estimates are independent and the 3σ test is a real
    # statistical comparison (with one seed the two renders agree to the last bit).
    for frame, y_up, seed in (("zup_m", False, "0"), ("yup_cm", True, "1")):
        usd = write_box_room(tmp_path / f"room_{frame}.usda", y_up_cm=y_up)
        out = tmp_path / frame
        assert main(["render", str(usd), "--out", str(out), "--queries", str(queries), "--scene-points", "200",
                     "--min-spp", "256", "--max-spp", "1024", "--seed", seed, "--views", "0"]) == 0
        assert "warning" not in capsys.readouterr().err
        meta = _meta(out)
        assert meta["references"]["queries_kept"] == len(ROOM_QUERIES), meta["references"]["dropped"]
        qid, values = read_queries(out / "queries.parquet")
        np.testing.assert_allclose(values[:, 6:9], np.tile(WALL_ALBEDO, (len(qid), 1)), atol=1e-6)
        results[frame] = (meta, read_ground_truth(out / "ground_truth.parquet"))
    (meta_a, a), (meta_b, b) = results["zup_m"], results["yup_cm"]
    np.testing.assert_allclose(meta_b["bounds"]["min"], meta_a["bounds"]["min"], atol=1e-5)
    np.testing.assert_allclose(meta_b["bounds"]["max"], [*ROOM[:2], ROOM[2]], atol=1e-5)
    assert np.array_equal(a["query_id"], b["query_id"])
    assert (a["irradiance"] > 0).all()
    combined = np.sqrt(a["stderr"].astype(np.float64) ** 2 + b["stderr"].astype(np.float64) ** 2)
    diff = np.abs(a["irradiance"].astype(np.float64) - b["irradiance"])
    assert (diff <= 3 * combined + 1e-6).all(), (diff / combined).max()


# --- queries files ----------------------------------------------------------------------------


def test_queries_without_albedo_take_it_from_the_scene_and_keep_ids(room_usd, tmp_path, capsys):
    rows = ROOM_QUERIES.copy()
    rows[0, 3:6] = (0.0, 0.0, 1.004)  # slightly off unit length: normalized
    rows = np.concatenate([rows, [[2.0, 1.5, 1.0, 0, 0, 1]]])  # in mid-air: dropped by the probe check
    ids = np.arange(100, 100 + len(rows), dtype=np.uint32)[::-1].copy()
    f = write_queries_file(tmp_path / "q.parquet", rows, query_id=pa.array(ids))
    out = tmp_path / "out"
    assert main(["render", str(room_usd), "--out", str(out), "--queries", str(f), *RENDER_FAST]) == 0
    qid, values = read_queries(out / "queries.parquet")
    assert list(qid) == list(ids[:-1])
    np.testing.assert_allclose(values[:, 6:9], np.tile(WALL_ALBEDO, (len(qid), 1)), atol=1e-6)
    np.testing.assert_allclose(values[0, 3:6], [0, 0, 1], atol=1e-7)
    meta = _meta(out)
    assert meta["queries"]["source"] == "file" and meta["queries"]["albedo"] == "scene"
    assert meta["queries"]["normalized_normals"] == 1
    assert meta["references"]["dropped"]["missed"] == 1 and meta["queries"]["kept"] == len(rows) - 1
    assert np.array_equal(read_ground_truth(out / "ground_truth.parquet")["query_id"], qid)

    # given albedo is kept as given
    albedo = {c: pa.array(np.full(len(ROOM_QUERIES), v, np.float32))
              for c, v in zip(("albedo_r", "albedo_g", "albedo_b"), (0.1, 0.2, 0.3), strict=True)}
    f2 = write_queries_file(tmp_path / "q2.parquet", **albedo)
    out2 = tmp_path / "out2"
    assert main(["render", str(room_usd), "--out", str(out2), "--queries", str(f2), *RENDER_FAST]) == 0
    _, values2 = read_queries(out2 / "queries.parquet")
    np.testing.assert_allclose(values2[:, 6:9], np.tile((0.1, 0.2, 0.3), (len(values2), 1)), atol=1e-7)


def _bad_files(tmp: Path) -> dict[str, tuple[Path, str]]:
    n = len(ROOM_QUERIES)
    cases: dict[str, tuple[Path, str]] = {}

    def rows(**edit):
        r = ROOM_QUERIES.copy()
        for (i, j), v in edit.get("at", {}).items():
            r[i, j] = v
        return r

    def put(name, path, expect):
        cases[name] = (path, expect)

    t = pa.table({c: pa.array(ROOM_QUERIES[:, k]) for k, c in enumerate(("x", "y", "z", "nx", "ny"))})
    pq.write_table(t, tmp / "missing.parquet")
    put("missing column", tmp / "missing.parquet", "missing column(s) nz")
    t = pa.table({"x": pa.array(["a"] * n), **{c: pa.array(ROOM_QUERIES[:, k + 1])
                                                for k, c in enumerate(("y", "z", "nx", "ny", "nz"))}})
    pq.write_table(t, tmp / "strings.parquet")
    put("non-numeric", tmp / "strings.parquet", "x is string (needs numbers)")
    put("nan", write_queries_file(tmp / "nan.parquet", rows(at={(2, 1): np.nan})), "NaN or infinite")
    put("inf", write_queries_file(tmp / "inf.parquet", rows(at={(3, 5): np.inf})), "NaN or infinite")
    put("zero normal", write_queries_file(tmp / "zero.parquet", rows(at={(0, 5): 0.0})), "zero-length normal")
    put("long normal", write_queries_file(tmp / "long.parquet", rows(at={(1, 5): 2.0})), "not of unit length")
    put("duplicate ids", write_queries_file(tmp / "dup.parquet", query_id=pa.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 1],
                                                                              pa.uint32())), "duplicate query_id")
    put("float ids", write_queries_file(tmp / "fid.parquet", query_id=pa.array(np.arange(n, dtype=np.float64))),
        "query_id is double")
    put("negative ids", write_queries_file(tmp / "neg.parquet", query_id=pa.array(np.arange(n) - 1)),
        "uint32 range")
    put("empty", write_queries_file(tmp / "empty.parquet", ROOM_QUERIES[:0]), "no rows")
    put("partial albedo", write_queries_file(tmp / "pa.parquet", albedo_r=pa.array(np.ones(n, np.float32))),
        "not all of")
    put("albedo range", write_queries_file(tmp / "ar.parquet", **{c: pa.array(np.full(n, 1.5, np.float32))
                                                                  for c in ("albedo_r", "albedo_g", "albedo_b")}),
        "outside [0, 1]")
    (tmp / "text.parquet").write_text("x,y,z\n1,2,3\n")
    put("not parquet", tmp / "text.parquet", "not a readable Parquet file")
    put("no such file", tmp / "absent.parquet", "does not exist")
    return cases


def test_bad_queries_files_fail_in_one_line_and_write_nothing(room_usd, tmp_path, capsys):
    cases = _bad_files(tmp_path)
    out = tmp_path / "out"
    for name, (path, expect) in cases.items():
        line = _fails(capsys, ["render", str(room_usd), "--out", str(out), "--queries", str(path)])
        assert expect in line and str(path) in line, (name, line)
        assert not out.exists(), name
    with pytest.raises(UsageError, match="zero-length normal"):
        read_query_file(cases["zero normal"][0])


def test_num_queries_and_queries_exclude_each_other(room_usd, tmp_path, capsys):
    f = write_queries_file(tmp_path / "q.parquet")
    out = tmp_path / "out"
    line = _fails(capsys, ["render", str(room_usd), "--out", str(out), "--queries", str(f), "--num-queries", "5"])
    assert "not allowed with" in line
    assert not out.exists()
    assert "exclude each other" in " ".join(RenderConfig(room_usd, out, num_queries=5, queries_file=f).validate())
    problems = RenderConfig(room_usd, out, min_spp=64, max_spp=32, target_rel_error=2.0, seed=-1).validate()
    assert len(problems) == 3


# --- scenes that cannot be rendered, and the output folder ------------------------------------


def test_dark_scene_needs_allow_dark_and_then_renders_zeros(tmp_path, capsys):
    dark = write_box_room(tmp_path / "dark.usda", light=False)
    out = tmp_path / "out"
    line = _fails(capsys, ["render", str(dark), "--out", str(out), "--num-queries", "200", *RENDER_FAST])
    assert "no emitters" in line and "--allow-dark" in line
    assert not out.exists()
    assert main(["render", str(dark), "--out", str(out), "--num-queries", "200", *RENDER_FAST, "--allow-dark"]) == 0
    gt = read_ground_truth(out / "ground_truth.parquet")
    assert len(gt["query_id"]) > 150
    assert (gt["irradiance"] == 0).all() and (gt["stderr"] == 0).all()


def test_missing_and_corrupt_usd_fail_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.usda"
    bad.write_bytes(b"#usda 1.0\n(\n def Xform ")
    for path in (tmp_path / "absent.usda", bad):
        line = _fails(capsys, ["render", str(path), "--out", str(tmp_path / "out")])
        assert "cannot read" in line
        assert not (tmp_path / "out").exists()


def test_glossy_surfaces_get_queries_from_the_gather_estimator(tmp_path):
    # the floor is a UsdPreviewSurface that authors only diffuseColor: roughness 0.5 by the specification
    usd = write_box_room(tmp_path / "glossy.usda", glossy_floor=True)
    out = tmp_path / "sampled"
    assert main(["render", str(usd), "--out", str(out), "--num-queries", "300", *RENDER_FAST, "--views", "1",
                 "--resolution", "24x24", "--pt-spp", "0"]) == 0
    meta = _meta(out)
    est = meta["references"]["estimators"]
    qid, values = read_queries(out / "queries.parquet")
    sampled = len(qid) - meta["views"][0]["queries"]
    on_floor = np.abs(values[:sampled, 2]) < 1e-6
    # area-uniform over every mesh: the floor holds 12 of the room's 62 m² of surface
    assert 0.1 < on_floor.mean() < 0.3, on_floor.mean()
    np.testing.assert_allclose(values[:sampled][on_floor, 6:9], np.broadcast_to(WALL_ALBEDO, (on_floor.sum(), 3)),
                               rtol=1e-6)  # the floor's diffuse colour
    assert est["gather"] == int(on_floor.sum()) and est["probe"] == sampled - est["gather"]
    assert meta["queries"]["surfaces"] == "all meshes" and meta["references"]["dropped"]["glossy"] == 0
    view = json.loads((out / "views" / "view_00.json").read_text())
    view_rows = values[sampled:]
    assert view["counts"]["pixels_non_lambertian"] == 0
    assert view["counts"]["queries_gather"] == int((np.abs(view_rows[:, 2]) < 1e-6).sum())
    gt = read_ground_truth(out / "ground_truth.parquet")
    assert np.isfinite(gt["irradiance"]).all() and (gt["irradiance"][:sampled][on_floor] > 0).all()


def test_stage_cameras_make_the_first_views(tmp_path, capsys):
    from pxr import Gf, Usd, UsdGeom

    usd = write_box_room(tmp_path / "room.usda")
    stage = Usd.Stage.Open(str(usd))
    cam = UsdGeom.Camera.Define(stage, "/Room/Cameras/shot")
    eye, target = Gf.Vec3d(0.6, 0.5, 1.4), Gf.Vec3d(3.0, 2.5, 0.8)
    cam.AddTransformOp().Set(Gf.Matrix4d().SetLookAt(eye, target, Gf.Vec3d(0, 0, 1)).GetInverse())
    cam.CreateFocalLengthAttr(20.0)
    cam.CreateVerticalApertureAttr(20.955)
    cam.CreateHorizontalApertureAttr(20.955)  # square aperture, a 32x24 resolution: warned
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 3.0))
    stage.Save()
    out = tmp_path / "out"
    assert main(["render", str(usd), "--out", str(out), "--num-queries", "100", *RENDER_FAST, "--views", "2",
                 "--resolution", "32x24", "--pt-spp", "0"]) == 0
    err = capsys.readouterr().err
    assert "camera 'shot'" in err and "aspect ratio" in err
    first = json.loads((out / "views" / "view_00.json").read_text())
    second = json.loads((out / "views" / "view_01.json").read_text())
    np.testing.assert_allclose(first["camera"]["position"], list(eye), atol=1e-6)
    forward = np.subtract(first["camera"]["target"], first["camera"]["position"])
    np.testing.assert_allclose(forward / np.linalg.norm(forward), np.subtract(target, eye) / np.linalg.norm(
        np.subtract(target, eye)), atol=1e-6)
    assert first["camera"]["fov_deg"] == pytest.approx(2 * np.degrees(np.arctan(20.955 / 40)), rel=1e-6)
    assert first["camera"]["name"] == "shot" and second["camera"]["name"] != "shot"  # the second view is placed
    # the clipping range: nothing farther than 3 m is seen in the closed room
    assert first["counts"]["pixels_miss"] > 0 and second["counts"]["pixels_miss"] == 0
    out2 = tmp_path / "placed"
    assert main(["render", str(usd), "--out", str(out2), "--num-queries", "100", *RENDER_FAST, "--views", "1",
                 "--resolution", "32x24", "--pt-spp", "0", "--no-stage-cameras"]) == 0
    assert json.loads((out2 / "views" / "view_00.json").read_text())["camera"]["name"] != "shot"


def test_lambertian_only_keeps_queries_off_glossy_surfaces(tmp_path, capsys):
    usd = write_box_room(tmp_path / "glossy.usda", glossy_floor=True)
    out = tmp_path / "sampled"
    assert main(["render", str(usd), "--out", str(out), "--num-queries", "300", "--lambertian-only",
                 *RENDER_FAST, "--views", "1", "--resolution", "24x24", "--pt-spp", "0"]) == 0
    _, values = read_queries(out / "queries.parquet")
    view = json.loads((out / "views" / "view_00.json").read_text())
    sampled = len(values) - view["counts"]["queries"]
    assert (values[:sampled, 2] > 1e-3).all()  # none on the glossy floor
    assert view["counts"]["queries_gather"] == 0
    assert _meta(out)["references"]["estimators"]["gather"] == 0
    f = write_queries_file(tmp_path / "q.parquet")
    out2 = tmp_path / "from_file"
    assert main(["render", str(usd), "--out", str(out2), "--queries", str(f), "--lambertian-only", *RENDER_FAST]) == 0
    dropped = _meta(out2)["references"]["dropped"]
    assert dropped["glossy"] == 4 and _meta(out2)["queries"]["kept"] == len(ROOM_QUERIES) - 4


def test_existing_folder_needs_overwrite_and_stays_intact_on_errors(room_usd, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    args = ["render", str(room_usd), "--out", str(out), "--num-queries", "200", *RENDER_FAST]
    assert main(args) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    line = _fails(capsys, args)
    assert "not empty" in line and "--overwrite" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before

    # an error while writing leaves the old folder as it was and no scratch beside it
    import gi_bench.pipeline.scene_folder as scene_folder

    def broken(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(scene_folder, "write_ground_truth", broken)  # the one writer of scene folders
    assert "No space left" in _fails(capsys, [*args, "--overwrite"])
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []

    # --overwrite replaces an earlier render; the same seed gives the same content
    assert main([*args, "--overwrite"]) == 0
    for name in ("scene_points.parquet", "queries.parquet", "ground_truth.parquet", "scene.usdc", "meta.json"):
        assert (out / name).read_bytes() == before[name], name

    # ... but never a folder holding anything else
    (out / "notes.txt").write_text("mine")
    line = _fails(capsys, [*args, "--overwrite"])
    assert "notes.txt" in line and (out / "notes.txt").read_text() == "mine"

    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["render", str(room_usd), "--out", str(empty), "--num-queries", "50", *RENDER_FAST]) == 0
    assert {p.name for p in empty.iterdir()} == FILES


def test_reader_warnings_go_to_stderr_and_meta(tmp_path, capsys):
    usd = write_box_room(tmp_path / "patch.usda", unbound_patch=True)
    out = tmp_path / "out"
    assert main(["render", str(usd), "--out", str(out), "--num-queries", "100", *RENDER_FAST]) == 0
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines and all(line.startswith("gi-bench: warning: ") for line in lines), captured.err
    assert any("/Room/Geometry/patch" in line and "no bound material" in line for line in lines)
    meta = _meta(out)
    assert [f"gi-bench: warning: {w}" for w in meta["reader_warnings"]] == lines
    assert "1 reader warning(s)" in captured.out
