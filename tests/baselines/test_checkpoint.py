"""Self-describing checkpoints: round trip, weights_only loading, atomic writes, clear errors."""

import zipfile

import pytest
import torch

from gi_bench.baselines import checkpoint as ckpt
from gi_bench.baselines.constant import ConstantConfig, ConstantIrradiance
from gi_bench.errors import UsageError


def _model(value=0.7):
    return ConstantIrradiance(ConstantConfig(init_irradiance=value))


def test_round_trip_rebuilds_the_model_with_no_user_code(tmp_path):
    m = _model(0.7)
    with torch.no_grad():
        m.raw.add_(torch.tensor([0.1, -0.2, 0.3]))
    path = ckpt.save_checkpoint(tmp_path / "model.pt", m, training={"steps": 5, "val": {"loss": 0.5}})
    raw = torch.load(path, weights_only=True)  # plain types only
    assert set(raw) == {"kind", "format_version", "model_name", "model_config", "state_dict", "training"}
    assert raw["model_name"] == "constant" and raw["format_version"] == ckpt.CHECKPOINT_FORMAT_VERSION
    loaded, info = ckpt.load_checkpoint(path)
    assert isinstance(loaded, ConstantIrradiance) and not loaded.training
    assert info.model_config == {"init_irradiance": 0.7, "trainable": True} and info.training["val"] == {"loss": 0.5}
    assert torch.equal(loaded.raw, m.raw)
    x = (torch.randn(5, 12), torch.randn(4, 9))
    assert torch.equal(loaded(*x), m(*x))
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]  # no temporary left behind


def test_training_record_is_made_plain(tmp_path):
    # torch.__version__ is a TorchVersion object, which weights_only loading refuses: it must be stored as str
    path = ckpt.save_checkpoint(tmp_path / "m.pt", _model(), training={"torch": torch.__version__})
    _, info = ckpt.load_checkpoint(path)
    assert info.training["torch"] == str(torch.__version__)


def test_resume_state_is_kept_and_can_be_stripped(tmp_path):
    m = _model()
    opt = torch.optim.AdamW(m.parameters(), lr=0.1)
    m(torch.zeros(1, 12), torch.zeros(3, 9)).sum().backward()
    opt.step()
    resume = {"step": 1, "optimizer": opt.state_dict(), "rng": {"torch": torch.get_rng_state()}}
    path = ckpt.save_checkpoint(tmp_path / "train.pt", m, training={}, resume=resume)
    _, info = ckpt.load_checkpoint(path)
    assert info.resume["step"] == 1
    opt2 = torch.optim.AdamW(_model().parameters(), lr=0.1)
    opt2.load_state_dict(info.resume["optimizer"])
    assert torch.equal(opt2.state_dict()["state"][0]["exp_avg"], opt.state_dict()["state"][0]["exp_avg"])
    small = ckpt.strip_resume_state(path, tmp_path / "release.pt")
    assert "resume" not in torch.load(small, weights_only=True)
    assert small.stat().st_size < path.stat().st_size
    assert torch.equal(ckpt.load_checkpoint(small)[0].raw, m.raw)


def test_a_failed_save_leaves_the_previous_file(tmp_path, monkeypatch):
    path = ckpt.save_checkpoint(tmp_path / "model.pt", _model(0.5))
    before = path.read_bytes()

    def broken_save(obj, f, *a, **k):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        ckpt.save_checkpoint(path, _model(2.0))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]


def test_bad_files_give_one_clear_error(tmp_path):
    good = ckpt.save_checkpoint(tmp_path / "good.pt", _model())
    with pytest.raises(UsageError, match="does not exist"):
        ckpt.load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(UsageError, match="not a file"):
        ckpt.load_checkpoint(tmp_path)
    (tmp_path / "text.pt").write_text("hello")
    with pytest.raises(UsageError, match="not a readable gi-bench checkpoint"):
        ckpt.load_checkpoint(tmp_path / "text.pt")
    (tmp_path / "trunc.pt").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(UsageError, match="corrupt, truncated"):
        ckpt.load_checkpoint(tmp_path / "trunc.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(UsageError, match="not a gi-bench checkpoint"):
        ckpt.load_checkpoint(tmp_path / "other.pt")


class _Pickled:  # a class in a pickle: weights_only loading must refuse it rather than run code
    pass


def test_pickled_objects_are_refused(tmp_path):
    torch.save({"kind": ckpt.CHECKPOINT_KIND, "obj": _Pickled()}, tmp_path / "evil.pt")
    with pytest.raises(UsageError, match="WeightsUnpickler|not a readable"):
        ckpt.load_checkpoint(tmp_path / "evil.pt")


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(format_version=99), "format 99"),
    (lambda d: d.update(model_name="resnet"), "does not know"),
    (lambda d: d.pop("state_dict"), "lacks state_dict"),
    (lambda d: d["state_dict"].update(extra=torch.zeros(1)), "weights do not fit"),
    (lambda d: d.update(model_config={"init_irradiance": -1}), "invalid constant model config"),
])
def test_damaged_payloads_are_named(tmp_path, change, message):
    path = ckpt.save_checkpoint(tmp_path / "m.pt", _model())
    data = torch.load(path, weights_only=True)
    change(data)
    torch.save(data, path)
    with pytest.raises(UsageError, match=message):
        ckpt.load_checkpoint(path)


def test_program_files_are_recognised_as_not_checkpoints(tmp_path):
    from gi_bench.baselines.export import StandardSignature

    traced = torch.jit.trace(StandardSignature(_model()), (torch.zeros(4, 12), torch.zeros(3, 9)))
    traced.save(str(tmp_path / "m.ts"))
    assert zipfile.is_zipfile(tmp_path / "m.ts")
    with pytest.raises(UsageError, match="TorchScript program, not a gi-bench checkpoint"):
        ckpt.load_checkpoint(tmp_path / "m.ts")


def _small_model(name: str):
    from gi_bench.baselines.registry import build_model, preset_names

    torch.manual_seed(0)
    try:
        model = build_model(name, preset="tiny" if "tiny" in preset_names(name) else None)
    except UsageError as exc:  # the LTE package is being finished alongside; its absence is not this test's failure
        pytest.skip(f"{name} cannot be built in this tree: {exc}")
    with torch.no_grad():  # move every weight off its initial value, so a load that silently re-initialises fails
        for p in model.parameters():
            p.add_(0.01 * torch.randn_like(p))
    return model.eval()


@pytest.mark.parametrize("name", ["constant", "renderformer", "lte"])
def test_round_trip_gives_identical_predictions_for_every_model(tmp_path, name):
    from gi_bench.baselines.export import example_inputs

    model = _small_model(name)
    scene, queries = example_inputs(300, 40)
    with torch.no_grad():
        before = model(scene, queries)
    path = ckpt.save_checkpoint(tmp_path / "model.pt", model, training={"steps": 0})
    loaded, info = ckpt.load_checkpoint(path)
    assert type(loaded) is type(model) and info.model_name == name and not loaded.training
    assert info.model_config == model.config.to_dict()
    with torch.no_grad():
        after = loaded(scene, queries)
    assert torch.equal(after, before)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt"]


def test_renderformer_kernel_is_recorded_in_the_checkpoint(tmp_path):
    import dataclasses

    from gi_bench.baselines.renderformer import RenderFormerBaseline, RenderFormerConfig

    model = RenderFormerBaseline(dataclasses.replace(RenderFormerConfig.preset("tiny"), attention="math"))
    path = ckpt.save_checkpoint(tmp_path / "m.pt", model)
    loaded, info = ckpt.load_checkpoint(path)
    assert info.model_config["attention"] == "math" and loaded.config.attention == "math"


def test_save_refuses_a_name_the_loader_could_not_rebuild(tmp_path):
    with pytest.raises(UsageError, match=r"unknown model 'constnat' \(did you mean 'constant'\?\)"):
        ckpt.save_checkpoint(tmp_path / "m.pt", _model(), model_name="constnat")
    assert not any(tmp_path.iterdir())
