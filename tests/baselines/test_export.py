"""`gi_bench.baselines.export`: standalone programs with the standard signature, verified, written atomically.

What exports (torch 2.13): constant -> torch.export, identical predictions; renderformer -> TorchScript
(torch.export specialises M in the decode chunk loop), equal within float32 tolerance at N and M other than
the traced ones, including M above the checkpoint's query_chunk; lte -> TorchScript calling the gi_bench::*
operators of gi_bench.baselines.lte.ops (loadable in a fresh process), equal to the checkpoint at other N and M
and in `gi-bench evaluate`; a model whose trace freezes a count is refused with the reason."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gi_bench.baselines.checkpoint import load_checkpoint, save_checkpoint
from gi_bench.baselines.constant import ConstantConfig, ConstantIrradiance
from gi_bench.baselines.export import example_inputs, export_model, load_model_file, model_file_kind
from gi_bench.baselines.registry import build_model, make_config
from gi_bench.errors import UsageError

RF_SMALL = dict(width=32, encoder_layers=1, decoder_layers=1, heads=2, ffn_hidden=64, query_chunk=64)
LTE_SMALL = dict(grouping_k=[8, 8], grouping_channels=[16, 16], enc_channels=[16, 16, 16], enc_heads=[1, 1, 1],
                 dec_channels=[16, 16], dec_heads=[1, 1], patch_size=32, decoder_k=8, decoder_channels=16)


def _constant_checkpoint(path):
    model = ConstantIrradiance(ConstantConfig(init_irradiance=0.3))
    with torch.no_grad():
        model.raw.add_(torch.tensor([0.5, -0.1, 0.2]))
    return save_checkpoint(path, model, training={"steps": 7})


def _checkpoint(path, name, preset, overrides):
    torch.manual_seed(0)
    model = build_model(name, config=make_config(name, preset, overrides))
    return save_checkpoint(path, model, name, training={"steps": 1})


def test_constant_exports_with_torch_export_and_predicts_identically(tmp_path):
    ckpt = _constant_checkpoint(tmp_path / "model.pt")
    out = tmp_path / "model.pt2"
    report = export_model(ckpt, out, example_sizes=(64, 16))
    assert report.method == "torch.export" and report.fallback_reason is None and report.max_abs_diff == 0
    assert model_file_kind(out) == "torch.export"
    loaded = load_model_file(out)
    assert loaded.kind == "torch.export" and loaded.metadata["model_name"] == "constant"
    assert loaded.metadata["training"] == {"steps": 7}
    model, _ = load_checkpoint(ckpt)
    for n, m in [(5, 3), (300, 1000), (1, 0)]:
        scene, queries = example_inputs(n, m, seed=n)
        got = loaded(scene, queries)
        assert got.shape == (m, 3) and got.dtype == torch.float32
        assert torch.equal(got, model(scene, queries))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt", "model.pt2"]  # no temporaries
    with pytest.raises(Exception, match="scene_points"):
        loaded(torch.zeros(4, 11), torch.zeros(2, 9))  # inputs are checked before the program runs


def test_torchscript_option_and_overwrite_rules(tmp_path):
    ckpt = _constant_checkpoint(tmp_path / "model.pt")
    out = tmp_path / "model.ts"
    export_model(ckpt, out, method="torchscript", example_sizes=(64, 16))
    assert model_file_kind(out) == "torchscript"
    before = out.read_bytes()
    with pytest.raises(UsageError, match="already exists; pass --overwrite"):
        export_model(ckpt, out, example_sizes=(64, 16))
    assert out.read_bytes() == before
    report = export_model(ckpt, out, method="torch.export", example_sizes=(64, 16), overwrite=True)
    assert report.method == "torch.export" and model_file_kind(out) == "torch.export"
    with pytest.raises(UsageError, match="unknown export method"):
        export_model(ckpt, tmp_path / "x.pt2", method="onnx")


def _export_and_check_report(ckpt, out, example_sizes, query_chunk):
    """Export `ckpt` to `out` with the default method and check what every program's report must say: a
    supported method, why torch.export was not used when it was not, and a verification above one chunk."""
    report = export_model(ckpt, out, example_sizes=example_sizes)
    assert report.method in ("torch.export", "torchscript")
    if report.method == "torchscript":
        assert "torch.export" in report.fallback_reason  # why the fallback was needed is recorded
    assert any(m > query_chunk for _, m in report.checked_sizes)
    return report


def test_renderformer_exports_dynamic_in_n_and_m(tmp_path):
    ckpt = _checkpoint(tmp_path / "rf.pt", "renderformer", "tiny", RF_SMALL)
    out = tmp_path / "rf.pt2"
    report = _export_and_check_report(ckpt, out, (96, 24), RF_SMALL["query_chunk"])
    loaded = load_model_file(out)
    assert loaded.metadata["method"] == report.method
    model, _ = load_checkpoint(ckpt)
    for n, m in [(50, 7), (130, 3 * RF_SMALL["query_chunk"] + 1)]:  # neither the traced size nor one chunk
        scene, queries = example_inputs(n, m, seed=m)
        with torch.no_grad():
            want = model(scene, queries)
        torch.testing.assert_close(loaded(scene, queries), want, rtol=1e-4, atol=1e-5)


LTE_CHUNKED = {**LTE_SMALL, "query_chunk": 64}
LTE_TOL = dict(rtol=1e-5, atol=1e-6)  # float32 rounding: decode chunking may change the last bit
SHIPPED_LTE = Path(__file__).resolve().parents[2] / "checkpoints" / "lte-tiny" / "model.pt"


def test_lte_exports_as_a_program_dynamic_in_n_and_m_calling_the_gi_bench_operators(tmp_path):
    ckpt = _checkpoint(tmp_path / "lte.pt", "lte", "tiny", LTE_CHUNKED)
    out = tmp_path / "lte.pt2"
    report = _export_and_check_report(ckpt, out, (400, 24), LTE_CHUNKED["query_chunk"])
    assert report.metadata["requires"] == ["gi_bench.baselines.lte.ops"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lte.pt", "lte.pt2"]  # no temporaries
    loaded = load_model_file(out)
    assert loaded.metadata["method"] == report.method and loaded.metadata["requires"] == report.metadata["requires"]
    if loaded.kind == "torchscript":
        kinds = {n.kind() for n in loaded.module.inlined_graph.nodes()}
        assert {"gi_bench::sample_centres", "gi_bench::knn", "gi_bench::patch_layout"} <= kinds
    model, _ = load_checkpoint(ckpt)
    # neither the traced size nor one chunk; fewer anchors than decoder_k; one scene point; no queries
    for n, m in [(650, 3 * LTE_CHUNKED["query_chunk"] + 1), (37, 5), (9, 4), (1, 3), (50, 0)]:
        scene, queries = example_inputs(n, m, seed=n)
        with torch.no_grad():
            want = model(scene, queries)
        torch.testing.assert_close(loaded(scene, queries), want, **LTE_TOL)


@pytest.mark.slow
def test_an_lte_program_loads_in_a_fresh_process_and_names_what_it_needs(tmp_path):
    import subprocess
    import sys

    ckpt = _checkpoint(tmp_path / "lte.pt", "lte", "tiny", LTE_CHUNKED)
    out = tmp_path / "lte.pt2"
    export_model(ckpt, out, example_sizes=(300, 16))
    code = ("import sys, torch\nfrom gi_bench.baselines.export import example_inputs, load_model_file\n"
            "assert 'gi_bench.baselines.lte.ops' not in sys.modules\n"
            f"m = load_model_file({str(out)!r})\nprint(tuple(m(*example_inputs(450, 7, seed=3)).shape))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().splitlines()[-1] == "(7, 3)"


def _program_with_record(path, record):
    import json

    class Twice(torch.nn.Module):
        def forward(self, scene_points, query_points):
            return query_points[:, :3] * 2

    torch.jit.save(torch.jit.script(Twice()), str(path), _extra_files={"gi_bench.json": json.dumps(record)})
    return path


def test_a_program_whose_operators_cannot_be_imported_is_one_clear_line(tmp_path):
    fine = load_model_file(_program_with_record(tmp_path / "a.pt", {"requires": ["gi_bench.baselines.lte.ops"]}))
    assert fine(*example_inputs(4, 2)).shape == (2, 3)
    missing = _program_with_record(tmp_path / "b.pt", {"requires": ["gi_bench.no_such_ops"]})
    with pytest.raises(UsageError, match="custom operators of 'gi_bench.no_such_ops', which cannot be imported") as err:
        load_model_file(missing)
    assert "\n" not in str(err.value)
    foreign = _program_with_record(tmp_path / "c.pt", {"requires": ["os"]})
    with pytest.raises(UsageError, match="only gi_bench modules are imported"):
        load_model_file(foreign)


def test_a_model_whose_counts_a_trace_would_freeze_is_refused_with_the_reason(tmp_path, monkeypatch):
    from gi_bench.baselines.lte import grouping
    from gi_bench.baselines.lte.sampling import centre_count, sample_indices

    ckpt = _checkpoint(tmp_path / "lte.pt", "lte", "tiny", LTE_SMALL)
    # the centre count in plain Python again (not the gi_bench::sample_centres operator): data-dependent
    monkeypatch.setattr(grouping.ops, "sample_centres",
                        lambda xyz, ratio, sampler, fps_max: sample_indices(xyz, centre_count(ratio, xyz.shape[0]),
                                                                            sampler, fps_max))
    out = tmp_path / "lte.pt2"
    with pytest.raises(UsageError, match="cannot export model 'lte': torch.export.*torchscript") as err:
        export_model(ckpt, out, example_sizes=(256, 32))
    assert "checkpoint itself" in str(err.value) and "\n" not in str(err.value)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["lte.pt"]
    loaded = load_model_file(ckpt)  # the checkpoint is the model file instead
    scene, queries = example_inputs(256, 9)
    assert loaded(scene, queries).shape == (9, 3)


@pytest.mark.slow
def test_the_shipped_lte_checkpoint_exports_and_evaluates_like_the_checkpoint(tmp_path, tiny_data):
    import numpy as np
    import pyarrow.parquet as pq

    from gi_bench.benchmark.evaluate import EvaluateConfig, run_evaluate

    out = tmp_path / "lte.pt2"
    report = export_model(SHIPPED_LTE, out, example_sizes=(1000, 64))
    loaded = load_model_file(out)
    model, _ = load_checkpoint(SHIPPED_LTE)
    scene, queries = example_inputs(1500, 200, seed=5)
    with torch.no_grad():
        want = model(scene, queries)
    torch.testing.assert_close(loaded(scene, queries), want, **LTE_TOL)
    preds = {}
    for name, path in [("program", out), ("checkpoint", SHIPPED_LTE)]:
        run_evaluate(EvaluateConfig(model=str(path), data=tiny_data, out=tmp_path / name, split="test", score=False,
                                    images=False, progress=False))
        t = pq.read_table(tmp_path / name / "predictions.parquet").sort_by([("scene_id", "ascending"),
                                                                            ("query_id", "ascending")])
        preds[name] = np.stack([t["irradiance_" + c].to_numpy() for c in "rgb"], 1)
    assert report.method in ("torch.export", "torchscript") and len(preds["program"]) > 0
    np.testing.assert_allclose(preds["program"], preds["checkpoint"], **LTE_TOL)


def test_corrupt_or_foreign_checkpoints_are_refused(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(UsageError, match="not a readable gi-bench checkpoint"):
        export_model(bad, tmp_path / "m.pt2")
    ckpt = _constant_checkpoint(tmp_path / "model.pt")
    export_model(ckpt, tmp_path / "m.pt2", example_sizes=(8, 4))
    with pytest.raises(UsageError, match="torch.export program, not a gi-bench checkpoint"):
        export_model(tmp_path / "m.pt2", tmp_path / "again.pt2")
    with pytest.raises(UsageError, match="does not exist"):
        export_model(tmp_path / "nope.pt", tmp_path / "n.pt2")
    assert not (tmp_path / "again.pt2").exists() and not (tmp_path / "n.pt2").exists()
