"""The explicit model registry: names, lazy imports, presets, overrides and "did you mean" errors."""

import importlib.util

import pytest
import torch

from gi_bench.baselines import registry
from gi_bench.baselines.constant import ConstantConfig, ConstantIrradiance
from gi_bench.errors import UsageError


def _available(name: str) -> bool:
    module = registry.MODELS[name].model.split(":")[0]
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def test_registry_lists_the_three_models_explicitly():
    assert list(registry.MODELS) == ["lte", "renderformer", "constant"]
    for name, entry in registry.MODELS.items():
        assert entry.name == name and ":" in entry.model and ":" in entry.config


def test_build_constant_from_preset_config_and_dict():
    m = registry.build_model("constant")
    assert isinstance(m, ConstantIrradiance)
    m2 = registry.build_model("constant", config={"init_irradiance": 2.5})
    assert torch.allclose(m2.irradiance(), torch.full((3,), 2.5))
    m3 = registry.build_model("constant", config=ConstantConfig(0.5))
    assert torch.allclose(m3(torch.zeros(4, 12), torch.zeros(7, 9)), torch.full((7, 3), 0.5))
    with pytest.raises(UsageError, match="not both"):
        registry.build_model("constant", preset="default", config={"init_irradiance": 1.0})


def test_unknown_names_get_did_you_mean():
    with pytest.raises(UsageError, match=r"unknown model 'renderformr' \(did you mean 'renderformer'\?\)"):
        registry.build_model("renderformr")
    with pytest.raises(UsageError, match="choose one of lte, renderformer, constant"):
        registry.model_entry("resnet")
    with pytest.raises(UsageError, match=r"unknown preset 'defalt' for model 'constant' \(did you mean 'default'"):
        registry.build_model("constant", preset="defalt")


def test_overrides_are_checked_against_the_config_fields():
    cfg = registry.make_config("constant", overrides={"init_irradiance": 3.0})
    assert cfg.init_irradiance == 3.0
    with pytest.raises(UsageError, match="no field.*init_irradiance"):
        registry.make_config("constant", overrides={"init_irradiance_": 3.0})
    with pytest.raises(UsageError, match="invalid constant model config"):
        registry.make_config("constant", overrides={"init_irradiance": -1.0})


def test_config_round_trips_through_dict():
    cfg = ConstantConfig(init_irradiance=0.25)
    assert ConstantConfig.from_dict(cfg.to_dict()) == cfg


def test_constant_model_ignores_the_scene_and_is_positive():
    m = ConstantIrradiance(ConstantConfig(1e-3))
    a = m(torch.randn(10, 12), torch.randn(5, 9))
    b = m(torch.randn(99, 12), torch.randn(5, 9))
    assert torch.equal(a, b) and (a > 0).all()
    assert torch.allclose(a, torch.full((5, 3), 1e-3), rtol=1e-4)
    assert m(torch.randn(3, 12), torch.zeros(0, 9)).shape == (0, 3)


@pytest.mark.parametrize("name", ["lte", "renderformer"])
def test_real_models_build_from_their_default_preset(name):
    if not _available(name):
        pytest.skip(f"{name} is not implemented yet in this tree")
    model = registry.build_model(name)
    assert type(model).__name__ == registry.MODELS[name].model.split(":")[1]
    cfg = model.config
    assert type(cfg).from_dict(cfg.to_dict()).to_dict() == cfg.to_dict()
    assert registry.preset_names(name)  # a model declares the presets it accepts


def test_unknown_renderformer_preset_lists_the_presets():
    with pytest.raises(UsageError, match=r"unknown preset 'tinyy' for model 'renderformer' \(did you mean 'tiny'\?\); "
                                         r"choose one of default, paper, tiny"):
        registry.build_model("renderformer", preset="tinyy")
    with pytest.raises(UsageError, match=r"renderformer config has no field\(s\) widht \(did you mean 'width'\?\)"):
        registry.make_config("renderformer", "tiny", overrides={"widht": 32})


def test_renderformer_overrides_keep_the_kernel_in_the_config():
    cfg = registry.make_config("renderformer", "tiny", overrides={"attention": "math"})
    assert cfg.attention == "math" and cfg.to_dict()["attention"] == "math"
    with pytest.raises(UsageError, match="attention must be one of math, efficient"):
        registry.make_config("renderformer", "tiny", overrides={"attention": "flash"})


def test_a_fixed_constant_has_no_gradient():
    m = registry.build_model("constant", config={"init_irradiance": 2.0, "trainable": False})
    assert not m.raw.requires_grad and "raw" in m.state_dict()
    assert torch.allclose(m(torch.zeros(2, 12), torch.zeros(3, 9)), torch.full((3, 3), 2.0))
    with pytest.raises(UsageError, match="trainable must be true or false"):
        registry.build_model("constant", config={"trainable": "no"})


@pytest.mark.parametrize("scene, queries, message", [
    (torch.zeros(4, 11), torch.zeros(3, 9), r"scene_points must have shape \[n, 12\], got \[4, 11\]"),
    (torch.zeros(4, 12), torch.zeros(3, 8), r"query_points must have shape \[n, 9\], got \[3, 8\]"),
    (torch.zeros(0, 12), torch.zeros(3, 9), "scene_points is empty"),
    (torch.full((4, 12), float("nan")), torch.zeros(3, 9), "scene_points has non-finite values in 4 rows"),
])
def test_constant_model_checks_inputs_like_the_real_models(scene, queries, message):
    from gi_bench.baselines.common import ModelInputError

    with pytest.raises(ModelInputError, match=message):
        registry.build_model("constant")(scene, queries)


def test_importing_the_cli_and_registry_does_not_import_torch():
    import subprocess
    import sys

    code = ("import sys, gi_bench.cli, gi_bench.baselines.registry, gi_bench.baselines.checkpoint; "
            "assert 'torch' not in sys.modules, sorted(m for m in sys.modules if m.startswith('torch'))[:5]")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-2000:]
