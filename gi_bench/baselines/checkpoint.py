"""Self-describing model files (``model.pt``): what they hold, how they are written and read back.

A gi-bench checkpoint is one `torch.save` file holding only tensors and plain containers, so it
loads with ``torch.load(weights_only=True)`` (no pickled classes, no user code):

    kind            "gi-bench-checkpoint"
    format_version  CHECKPOINT_FORMAT_VERSION (int; bumped on any change of this layout)
    model_name      a key of `gi_bench.baselines.registry.MODELS` ("lte", "renderformer", "constant")
    model_config    the model config's ``to_dict()``
    state_dict      the model's parameters and buffers (CPU tensors)
    training        JSON-like summary of how it was trained (command, dataset identity, seed, steps,
                    wall time, val scores, device, versions); {} when unknown
    resume          optional, training checkpoints only: {"step", "optimizer", "scheduler", "rng",
                    "train_config", "log_rows"}: what `gi-bench train --resume` needs to continue
                    bit-exactly. A released model file may drop it (`strip_resume_state`): the model is
                    rebuilt from the first five keys alone.

`load_checkpoint(path)` rebuilds the model through the registry; a missing, truncated, foreign
or newer file raises one `UsageError` that names the file and the fix.
"""

from __future__ import annotations

import json
import os
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from gi_bench.baselines.registry import MODELS, build_model, model_entry
from gi_bench.errors import UsageError
from gi_bench.files import atomic_write_with

CHECKPOINT_KIND = "gi-bench-checkpoint"
CHECKPOINT_FORMAT_VERSION = 1
_REQUIRED = ("kind", "format_version", "model_name", "model_config", "state_dict", "training")


@dataclass
class CheckpointInfo:
    """Everything in a checkpoint except the weights."""

    path: Path
    model_name: str
    model_config: dict
    training: dict
    format_version: int
    resume: dict | None = field(default=None, repr=False)


def _atomic_torch_save(obj, path: Path) -> None:
    import torch

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_with(path, lambda f: torch.save(obj, f))


def checkpoint_payload(model, model_name: str, training: dict | None = None, resume: dict | None = None) -> dict:
    """The dict `save_checkpoint` writes (weights copied to the CPU)."""
    config = model.config.to_dict()
    state = {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}
    payload = {
        "kind": CHECKPOINT_KIND,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "model_name": model_name,
        "model_config": config,
        "state_dict": state,
        # through JSON, so the record holds only plain types (weights_only loading refuses e.g. TorchVersion)
        "training": json.loads(json.dumps(training or {}, default=str)),
    }
    if resume is not None:
        payload["resume"] = resume
    return payload


def save_checkpoint(path: str | os.PathLike, model, model_name: str | None = None, training: dict | None = None,
                    resume: dict | None = None) -> Path:
    """Write `model` as a gi-bench checkpoint at `path`, atomically (temporary sibling + rename), so `path`
    is always either the previous complete file or the new one. `model_name` defaults to the model
    module's ``MODEL_NAME``. Returns the path."""
    if model_name is None:
        model_name = getattr(sys.modules.get(type(model).__module__), "MODEL_NAME", None)
        if model_name is None:
            raise ValueError(f"{type(model).__name__} has no MODEL_NAME; pass model_name")
    model_entry(model_name)  # refuse names the loader could not rebuild
    path = Path(path)
    _atomic_torch_save(checkpoint_payload(model, model_name, training, resume), path)
    return path


def _describe_foreign(path: Path) -> str | None:
    """What a zip file that is not a gi-bench checkpoint is, going by its member names."""
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except (zipfile.BadZipFile, OSError):
        return None
    if any(n.split("/", 1)[-1].startswith("models/") or n.endswith("/archive_format") for n in names):
        return "a torch.export program"
    if any("/code/" in n for n in names) and any(n.endswith("constants.pkl") for n in names):
        return "a TorchScript program"
    return None


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The validated raw payload of a gi-bench checkpoint (tensors on the CPU)."""
    import torch

    path = Path(path)
    if not path.exists():
        raise UsageError(f"checkpoint {str(path)!r} does not exist; check the path")
    if not path.is_file():
        raise UsageError(f"checkpoint {str(path)!r} is not a file; give the model.pt file")
    foreign = _describe_foreign(path)
    if foreign:
        raise UsageError(f"{str(path)!r} is {foreign}, not a gi-bench checkpoint; load it with "
                         "gi_bench.baselines.export.load_model_file (training and export need a checkpoint)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - the unpickler fails in many ways on foreign bytes
        lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()] or [type(exc).__name__]
        # torch's weights_only refusal is a paragraph; the line naming the offending global is the useful one
        first = next((ln for ln in lines if ln.startswith("WeightsUnpickler error")), lines[0])
        raise UsageError(f"{str(path)!r} is not a readable gi-bench checkpoint ({first[:200]}); "
                         "it is corrupt, truncated or of another program: retrain or re-download it") from None
    if not isinstance(data, dict) or data.get("kind") != CHECKPOINT_KIND:
        raise UsageError(f"{str(path)!r} is a torch file but not a gi-bench checkpoint (no kind "
                         f"{CHECKPOINT_KIND!r}); save models with gi_bench.baselines.checkpoint.save_checkpoint")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise UsageError(f"{str(path)!r} lacks {', '.join(missing)}; the file is damaged: retrain or re-download it")
    version = data["format_version"]
    if not isinstance(version, int) or version > CHECKPOINT_FORMAT_VERSION or version < 1:
        raise UsageError(f"{str(path)!r} has checkpoint format {version!r}, this gi-bench reads up to "
                         f"{CHECKPOINT_FORMAT_VERSION}; upgrade gi-bench")
    if not isinstance(data["state_dict"], dict) or not isinstance(data["model_config"], dict):
        raise UsageError(f"{str(path)!r} has a malformed state_dict or model_config; retrain or re-download it")
    return data


def model_from_payload(data: dict, source: str = "checkpoint"):
    """Rebuild the model of a `read_checkpoint` payload (weights loaded, eval mode, CPU)."""
    name = data["model_name"]
    if not isinstance(name, str) or name not in _model_names():
        raise UsageError(f"{source} holds model {name!r}, which this gi-bench does not know; "
                         f"known models: {', '.join(_model_names())}")
    model_entry(name)
    model = build_model(name, config=data["model_config"])
    try:
        model.load_state_dict(data["state_dict"], strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        detail = " ".join(line.strip() for line in first[:3])[:300]
        raise UsageError(f"{source}: weights do not fit model {name!r} with its config ({detail}); "
                         "the checkpoint comes from another version of the model") from None
    model.eval()
    return model


def _model_names() -> list[str]:
    return list(MODELS)


def load_checkpoint(path: str | os.PathLike, device: str = "cpu"):
    """(model in eval mode on `device`, `CheckpointInfo`) of a gi-bench checkpoint. Needs no user code:
    the model class comes from the registry by the stored name."""
    path = Path(path)
    data = read_checkpoint(path)
    model = model_from_payload(data, source=repr(str(path))).to(device)
    info = CheckpointInfo(path=path, model_name=data["model_name"], model_config=dict(data["model_config"]),
                          training=dict(data["training"]), format_version=int(data["format_version"]),
                          resume=data.get("resume"))
    return model, info


def strip_resume_state(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """Copy checkpoint `src` to `dst` without its resume state (optimizer moments, RNG): the file to release."""
    data = read_checkpoint(src)
    data.pop("resume", None)
    dst = Path(dst)
    _atomic_torch_save(data, dst)
    return dst
