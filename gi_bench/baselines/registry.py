"""The explicit list of gi-bench models: name -> (config class, model class), imported lazily.

`MODELS` is a plain dict written out by hand (no import side effects, no decorators), so
`gi-bench --help` imports no torch and an unknown name gets a "did you mean" error listing
every model. `build_model(name, preset=..., config=...)` is the one way training, checkpoint
loading and export make a model.

Every registered model follows `gi_bench.baselines.common`: ``forward(scene_points [N, 12],
query_points [M, 9]) -> [M, 3]``, ``encode``/``decode``, a ``config`` attribute, and a config
class with ``preset(name)``, ``to_dict()`` and ``from_dict(d)``.
"""

from __future__ import annotations

import difflib
import importlib
from dataclasses import dataclass

from gi_bench.errors import UsageError


@dataclass(frozen=True)
class ModelEntry:
    """Where one model lives: ``module:attribute`` of its model and config classes."""

    name: str
    model: str
    config: str
    description: str
    default_preset: str

    def _load(self, target: str):
        module_name, attr = target.split(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise UsageError(f"model {self.name!r} cannot be imported ({exc}); install gi-bench with its "
                             "dependencies (make install)") from None
        try:
            return getattr(module, attr)
        except AttributeError:
            raise UsageError(f"model {self.name!r}: {module_name} has no {attr}; the model registry is out of "
                             "date with the code (report this as a bug)") from None

    def model_class(self):
        return self._load(self.model)

    def config_class(self):
        return self._load(self.config)


MODELS: dict[str, ModelEntry] = {
    "lte": ModelEntry(
        name="lte",
        model="gi_bench.baselines.lte.model:LightTransportEmbedding",
        config="gi_bench.baselines.lte.config:LTEConfig",
        description="light transport 3D embedding (point encoder + local query decoder)",
        default_preset="default",
    ),
    "renderformer": ModelEntry(
        name="renderformer",
        model="gi_bench.baselines.renderformer.model:RenderFormerBaseline",
        config="gi_bench.baselines.renderformer.config:RenderFormerConfig",
        description="quadratic global-attention baseline after RenderFormer",
        default_preset="default",
    ),
    "constant": ModelEntry(
        name="constant",
        model="gi_bench.baselines.constant:ConstantIrradiance",
        config="gi_bench.baselines.constant:ConstantConfig",
        description="one learned RGB irradiance for every query (leaderboard anchor)",
        default_preset="default",
    ),
}


def did_you_mean(name: str, choices) -> str:
    """`` (did you mean 'x'?)`` when a choice is close to `name`, else an empty string."""
    close = difflib.get_close_matches(str(name), list(choices), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def model_entry(name: str) -> ModelEntry:
    """The registry entry of `name`, or a `UsageError` that lists every model."""
    entry = MODELS.get(name)
    if entry is None:
        raise UsageError(f"unknown model {name!r}{did_you_mean(name, MODELS)}; choose one of {', '.join(MODELS)}")
    return entry


def preset_names(name: str) -> list[str]:
    """The preset names the model's config class declares (empty when it declares none)."""
    cls = model_entry(name).config_class()
    presets = getattr(cls, "PRESETS", None)
    if presets is None and callable(getattr(cls, "presets", None)):
        presets = cls.presets()
    return sorted(presets) if presets is not None else []


def make_config(name: str, preset: str | None = None, overrides: dict | None = None):
    """The config of model `name`: its `preset` (default: the registry's default preset), with `overrides`
    (field -> value) applied through ``from_dict``."""
    entry = model_entry(name)
    cls = entry.config_class()
    preset = entry.default_preset if preset is None else preset
    try:
        config = cls.preset(preset)
    except (KeyError, ValueError) as exc:
        names = preset_names(name)
        hint = f"{did_you_mean(preset, names)}; choose one of {', '.join(names)}" if names else f" ({exc})"
        raise UsageError(f"unknown preset {preset!r} for model {name!r}{hint}") from None
    if overrides:
        data = config.to_dict()
        unknown = sorted(set(overrides) - set(data))
        if unknown:
            raise UsageError(f"{name} config has no field(s) {', '.join(unknown)}{did_you_mean(unknown[0], data)}; "
                             f"fields are {', '.join(sorted(data))}")
        data.update(overrides)
        config = config_from_dict(name, data)
    return config


def config_from_dict(name: str, data: dict):
    """Rebuild model `name`'s config from ``to_dict()`` output; bad data -> `UsageError`."""
    cls = model_entry(name).config_class()
    try:
        return cls.from_dict(dict(data))
    except (TypeError, ValueError, KeyError) as exc:
        raise UsageError(f"invalid {name} model config ({exc}); use a config written by this gi-bench") from None


def build_model(name: str, preset: str | None = None, config=None):
    """A freshly initialised model `name`, from `config` (a config object or a ``to_dict`` dict) or else
    from `preset` (default: the model's default preset). Giving both is an error."""
    entry = model_entry(name)
    if config is not None and preset is not None:
        raise UsageError("give a model preset or a model config, not both")
    if config is None:
        config = make_config(name, preset)
    elif isinstance(config, dict):
        config = config_from_dict(name, config)
    elif not isinstance(config, entry.config_class()):
        raise UsageError(f"config for model {name!r} must be a {entry.config_class().__name__}, "
                         f"got {type(config).__name__}")
    return entry.model_class()(config)
