"""`gi-bench evaluate MODEL`: run a model on a split, time it, measure its memory, write a standard submission.

What it produces (``--out SUBMISSION_DIR``)::

    SUBMISSION_DIR/predictions.parquet   one row per query of every scene of the split (view rows included)
    SUBMISSION_DIR/submission.json       model, training data, hardware, per-scene timings, dataset identity
    SUBMISSION_DIR/results.json          the scores (`gi_bench.benchmark.score`), when the split has ground truth

MODEL is a gi-bench checkpoint (``gi-bench train``), a torch.export ``.pt2`` or a TorchScript file with
the standard signature ``(scene_points [N,12], query_points [M,9]) -> [M,3]``, or one of the built-in
anchors: ``constant`` (one RGB irradiance everywhere, 1 W·m⁻² unless ``--constant-value``) and
``oracle`` (reads the split's own ground truth: the perfect score, for tests and as the top anchor).
A file literally named ``constant`` or ``oracle`` must be given as ``./constant``.

How a scene is run and measured
-------------------------------
1. Load its scene points and queries (not timed as model time; counted in ``wall_s``).
2. Encoder: ``encode(scene_points)`` once, timed (after a CUDA sync on a GPU).
3. Decoder: the queries in chunks of ``--batch-queries`` — the surface queries first, then each view's raster
   rows on their own, so ``timings.scenes[s].views[v].decoder_s`` is the time to decode that view alone
   (the run-time-vs-error study uses it). ``decoder_s`` is the sum over all chunks.
4. Peak memory: on CUDA ``torch.cuda.max_memory_allocated`` minus what was allocated before the scene;
   on a CPU the process's peak resident set size during the scene (``VmHWM``, reset before each scene)
   minus its resident size before it — what the model needed beyond its weights and the libraries.

Programs (torch.export / TorchScript) have one entry point, so they cannot be timed apart: their whole
forward runs per chunk and is counted as decoder time (encoder_s = 0, said in the submission's notes);
every chunk re-encodes the scene, so give programs a large ``--batch-queries``.

Every output must pass the checks a model output must pass: shape [m, 3], finite, >= 0. A model that
returns NaN or a wrong shape stops the run with one line naming the scene; nothing is written.

Resuming: each finished scene is kept in ``SUBMISSION_DIR/.partial/`` (predictions + timings, written
atomically) with the run's identity (model file sha256, dataset manifest sha256, split, device, chunk
size). A rerun of the same command resumes after the last finished scene; a different run refuses until
``--overwrite``. The final files are written atomically, predictions first, then submission.json, then
results.json, and ``.partial/`` is removed only after all of them (renamed to a ``.trash-`` name first), so a
run killed at any moment, even after submission.json, is finished by rerunning the same command. Scratch
(``.tmp-*``, ``.trash-*``) left in SUBMISSION_DIR by a killed run (its process gone) is removed by the next run.
"""

from __future__ import annotations

import gc
import hashlib
import io
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gi_bench.baselines.checkpoint import load_checkpoint
from gi_bench.benchmark.scaling import _vm_kib
from gi_bench.benchmark.submission import RESULTS_NAME, SUBMISSION_NAME, validate_submission, write_predictions
from gi_bench.dataset.align import align_query_ids
from gi_bench.dataset.layout import GROUND_TRUTH_NAME, QUERIES_NAME, SCENE_POINTS_NAME, DatasetLayout
from gi_bench.dataset.layout import view_id as view_name
from gi_bench.errors import UsageError
from gi_bench.files import (
    TEMP_PREFIX,
    TRASH_PREFIX,
    atomic_write_bytes,
    atomic_write_text,
    discard,
    fsync_dir,
    scratch_owner_alive,
    sha256_file,
)
from gi_bench.machine import cpu_name
from gi_bench.progress import LogProgress, Progress, bar
from gi_bench.timestamps import utc_now

BUILTIN_MODELS = ("constant", "oracle")
PARTIAL_DIR = ".partial"
IMAGES_PREFIX = "results_images"  # score.py's per-scoring image folders: results_images-<token>
RUN_STATE_NAME = "run.json"
DEFAULT_BATCH_QUERIES = 65536
EVAL_RUN_KIND = "gi-bench-evaluate-partial"
EVAL_RUN_VERSION = 1


@dataclass
class EvaluateConfig:
    """One `gi-bench evaluate` run."""

    model: str  # a model file path, or "constant" / "oracle"
    data: str | os.PathLike
    out: str | os.PathLike
    split: str = "val"
    device: str = "cpu"
    name: str | None = None  # leaderboard name (default: the model's)
    version: str | None = None  # model version (default: from the file's sha256)
    batch_queries: int = DEFAULT_BATCH_QUERIES
    constant_value: float = 1.0  # irradiance of the built-in constant, every channel
    overwrite: bool = False
    score: bool = True  # also write results.json when the split has ground truth
    images: bool = True  # with score: reference/prediction/error PNGs for the leaderboard
    progress: object = None  # a file to write progress lines to (default: stderr); False: quiet


@dataclass
class SceneTiming:
    encoder_s: float
    decoder_s: float
    peak_memory_bytes: int
    device: str
    queries: int
    views: dict[str, dict] = field(default_factory=dict)
    wall_s: float = 0.0

    def to_submission(self) -> dict:
        out = {"encoder_s": self.encoder_s, "decoder_s": self.decoder_s, "peak_memory_bytes": self.peak_memory_bytes,
               "device": self.device, "queries": self.queries}
        if self.views:
            out["views"] = self.views
        return out


@dataclass
class EvaluateReport:
    out: Path
    scenes: int
    resumed: int
    rows: int
    encoder_s: float
    decoder_s: float
    wall_s: float
    peak_memory_bytes: int
    results: dict | None = None
    table: str = ""

    def summary_line(self) -> str:
        resumed = f" ({self.resumed} resumed)" if self.resumed else ""
        scored = f"; scores in {str(self.out / 'results.json')!r}" if self.results else ""
        return (f"gi-bench: evaluated {self.scenes} scenes{resumed}, {self.rows} queries: "
                f"encoder {self.encoder_s:.3f} s, decoder {self.decoder_s:.3f} s, "
                f"peak {self.peak_memory_bytes / 2**20:.1f} MiB; submission in {str(self.out)!r}{scored}")


# --- the model side ------------------------------------------------------------------------------


class _Runner:
    """A model as encode(scene) / decode(state, queries, rows) with a description for submission.json."""

    kind = "model"
    separable = True  # encoder and decoder timed apart

    def encode(self, scene):  # pragma: no cover - interface
        raise NotImplementedError

    def decode(self, state, queries, rows: np.ndarray):  # pragma: no cover - interface
        raise NotImplementedError

    def model_block(self) -> dict:  # pragma: no cover - interface
        raise NotImplementedError

    def training_block(self) -> dict:
        return {"description": "none (not a learned method)"}

    def identity(self) -> dict:  # pragma: no cover - interface
        raise NotImplementedError


class _ModuleRunner(_Runner):
    """A gi-bench checkpoint: the rebuilt nn.Module's own encode/decode."""

    def __init__(self, path: Path, device, digest: str) -> None:
        self.path, self.digest = path, digest
        self.module, self.info = load_checkpoint(path, device=device)
        self.device = device

    def encode(self, scene):
        return self.module.encode(scene.scene_points_t)

    def decode(self, state, queries, rows):
        return self.module.decode(state, queries)

    def model_block(self) -> dict:
        preset = self.info.training.get("preset")
        name = f"{self.info.model_name}-{preset}" if preset else self.info.model_name
        params = sum(p.numel() for p in self.module.parameters())
        return {"name": name, "version": f"sha256:{self.digest[:12]}", "parameters": int(params),
                "description": f"gi-bench checkpoint {self.path.name} (model {self.info.model_name!r})"}

    def training_block(self) -> dict:
        data = self.info.training.get("dataset") or {}
        if not data:
            return {"description": "unknown (the checkpoint has no training record)"}
        words = (f"gi-bench dataset preset {data.get('preset')!r} seed {data.get('seed')} ({data.get('num_scenes')} "
                 f"scenes, train split), {self.info.training.get('steps')} steps")
        block = {"description": words, "dataset_name": f"gi-bench/{data.get('preset')}"}
        if data.get("manifest_sha256"):
            block["dataset_version"] = f"manifest sha256 {data['manifest_sha256']}"
        return block

    def identity(self) -> dict:
        return {"model": "file", "sha256": self.digest}


class _ProgramRunner(_Runner):
    """A torch.export / TorchScript program: one forward per chunk (encoder not separable)."""

    separable = False

    def __init__(self, path: Path, device, digest: str) -> None:
        from gi_bench.baselines.export import load_model_file

        self.path, self.digest = path, digest
        self.loaded = load_model_file(path, device=device)
        self.kind = self.loaded.kind

    def encode(self, scene):
        return scene.scene_points_t

    def decode(self, state, queries, rows):
        return self.loaded(state, queries)

    def model_block(self) -> dict:
        meta = self.loaded.metadata
        module = self.loaded.module
        try:
            params = sum(p.numel() for p in module.parameters()) if module is not None else 0
        except Exception:  # noqa: BLE001 - some programs expose no parameters()
            params = 0
        name = meta.get("model_name") or self.path.stem
        return {"name": str(name), "version": f"sha256:{self.digest[:12]}", "parameters": int(params),
                "description": f"{self.kind} program {self.path.name}"}

    def training_block(self) -> dict:
        training = self.loaded.metadata.get("training") or {}
        data = training.get("dataset") or {}
        if not data:
            return {"description": "unknown (the program records no training data)"}
        return {"description": f"gi-bench dataset preset {data.get('preset')!r} seed {data.get('seed')} "
                               f"({data.get('num_scenes')} scenes, train split)",
                "dataset_name": f"gi-bench/{data.get('preset')}"}

    def identity(self) -> dict:
        return {"model": "file", "sha256": self.digest}


class _ConstantRunner(_Runner):
    kind = "builtin"

    def __init__(self, value: float) -> None:
        if not (np.isfinite(value) and value >= 0):
            raise UsageError(f"--constant-value must be a finite number >= 0, got {value}; pass e.g. 1.0")
        self.value = float(value)

    def encode(self, scene):
        return None

    def decode(self, state, queries, rows):
        import torch

        return torch.full((queries.shape[0], 3), self.value, dtype=torch.float32)

    def model_block(self) -> dict:
        return {"name": "constant", "version": f"{self.value:g}", "parameters": 0,
                "description": f"built-in anchor: irradiance {self.value:g} W/m^2 in every channel at every query"}

    def identity(self) -> dict:
        return {"model": "constant", "value": self.value}


class _OracleRunner(_Runner):
    """Reads the split's ground truth: predictions equal the references (the perfect score)."""

    kind = "builtin"

    def __init__(self, data: Path) -> None:
        self.data = data

    def encode(self, scene):
        from gi_bench.dataset.io import read_ground_truth

        path = DatasetLayout(self.data).scene_file(scene.scene_id, GROUND_TRUTH_NAME)
        if not path.is_file():
            raise UsageError(f"scene {scene.scene_id} has no {GROUND_TRUTH_NAME}, so the oracle cannot run; "
                             "evaluate the oracle on a split with references")
        gt = read_ground_truth(path)
        pos = align_query_ids(gt["query_id"], scene.query_id,
                              f"scene {scene.scene_id}: the ground truth lacks some query ids of queries.parquet; "
                              "regenerate the scene's references")
        return gt["irradiance"][pos].astype(np.float32)

    def decode(self, state, queries, rows):
        import torch

        return torch.from_numpy(np.ascontiguousarray(state[rows]))

    def model_block(self) -> dict:
        return {"name": "oracle", "version": "ground-truth", "parameters": 0,
                "description": "built-in anchor: the split's own references submitted as predictions"}

    def training_block(self) -> dict:
        return {"description": "none (reads the evaluated split's ground truth)"}

    def identity(self) -> dict:
        return {"model": "oracle"}


def open_runner(model: str, data: Path, device, constant_value: float = 1.0) -> _Runner:
    """The runner for MODEL (a file path or a built-in name); `UsageError` for anything unusable."""
    if model == "constant":
        return _ConstantRunner(constant_value)
    if model == "oracle":
        return _OracleRunner(data)
    path = Path(model)
    if not path.exists():
        hint = " (built-in models: constant, oracle)" if os.sep not in model and "." not in model else ""
        raise UsageError(f"model file {model!r} does not exist{hint}; give a gi-bench checkpoint, a .pt2 or a "
                         "TorchScript file")
    if not path.is_file():
        raise UsageError(f"model {model!r} is a folder, not a model file; give the model.pt inside it")
    from gi_bench.baselines.export import model_file_kind

    kind = model_file_kind(path)
    digest = sha256_file(path)
    if kind == "checkpoint":
        return _ModuleRunner(path, device, digest)
    return _ProgramRunner(path, device, digest)


# --- measuring -----------------------------------------------------------------------------------


def _release_free_memory() -> None:
    """Give memory freed earlier in this process back to the OS (glibc ``malloc_trim``), so that the resident size
    before a scene is what is live: otherwise a scene (or a model evaluated before it in the same process) that
    freed a large block leaves it resident, the next scene reuses it without growing RSS, and its peak reads low."""
    import ctypes

    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: the peak may then read low after an earlier larger scene
        pass


class _Memory:
    """Peak memory of one scene: CUDA allocator peak, or VmHWM of this process (reset per scene)."""

    def __init__(self, device) -> None:
        import torch

        self.cuda = device.type == "cuda"
        self.torch = torch
        self.device = device

    def start(self) -> None:
        if self.cuda:
            self.torch.cuda.synchronize(self.device)
            self.torch.cuda.reset_peak_memory_stats(self.device)
            self.base = self.torch.cuda.memory_allocated(self.device)
        else:
            from gi_bench.benchmark.scaling import _reset_peak_rss, _vm_kib

            _release_free_memory()
            self.reset_ok = _reset_peak_rss()
            self.base = _vm_kib("VmRSS") * 1024
            self.base_hwm = _vm_kib("VmHWM") * 1024

    def peak(self) -> int:
        if self.cuda:
            self.torch.cuda.synchronize(self.device)
            return max(0, int(self.torch.cuda.max_memory_allocated(self.device) - self.base))

        hwm = _vm_kib("VmHWM") * 1024
        # Without a working reset (old kernels, some containers) VmHWM may hold an earlier, larger peak:
        # the growth over that earlier peak is then all that can be said.
        return max(0, int(hwm - (self.base if self.reset_ok else self.base_hwm)))


def _sync(device) -> None:
    if device.type == "cuda":
        import torch

        torch.cuda.synchronize(device)


@dataclass
class _Scene:
    scene_id: str
    scene_points_t: object
    queries_t: object
    query_id: np.ndarray
    view_id: np.ndarray


def _load_scene(data: Path, sid: str, device) -> _Scene:
    import torch

    from gi_bench.dataset.io import read_query_table, read_scene_points

    layout = DatasetLayout(data)
    for name in (SCENE_POINTS_NAME, QUERIES_NAME):
        if not layout.scene_file(sid, name).is_file():
            raise UsageError(f"scene {sid} of {str(data)!r} has no {name}; regenerate the dataset (gi-bench generate "
                             "resumes and redoes incomplete scenes)")
    points = read_scene_points(layout.scene_file(sid, SCENE_POINTS_NAME))
    table = read_query_table(layout.scene_file(sid, QUERIES_NAME))
    return _Scene(sid, torch.from_numpy(points).to(device), torch.from_numpy(table.values).to(device),
                  table.query_id, table.view_id.astype(np.int64))


def _chunks(view_id: np.ndarray, batch: int) -> list[tuple[str | None, np.ndarray]]:
    """[(view name or None for surface rows, row indices)] in decode order, each at most `batch` rows."""
    groups: list[tuple[str | None, np.ndarray]] = []
    surface = np.flatnonzero(view_id < 0)
    groups.append((None, surface))
    for k in np.unique(view_id[view_id >= 0]):
        groups.append((view_name(int(k)), np.flatnonzero(view_id == k)))
    out = []
    for name, rows in groups:
        for start in range(0, len(rows), batch):
            out.append((name, rows[start:start + batch]))
    return out


def _check_output(out, m: int, sid: str, what: str) -> np.ndarray:
    import torch

    if not isinstance(out, torch.Tensor):
        raise UsageError(f"scene {sid}: the model returned {type(out).__name__}, not a tensor; its decoder must "
                         "return an [M, 3] tensor")
    if tuple(out.shape) != (m, 3):
        raise UsageError(f"scene {sid}: the model returned shape {list(out.shape)} for {m} {what}, not [{m}, 3]; "
                         "it does not follow the standard signature")
    arr = out.detach().float().cpu().numpy()
    finite = np.isfinite(arr)
    if not finite.all():
        raise UsageError(f"scene {sid}: the model returned {int(arr.size - finite.sum())} NaN/Inf value(s); fix the "
                         "model (nothing was written for this scene)")
    if (arr < 0).any():
        raise UsageError(f"scene {sid}: the model returned {int((arr < 0).sum())} negative irradiance value(s); "
                         "irradiance is >= 0 (end the model with a softplus/ReLU or clamp)")
    return arr


def run_scene(runner: _Runner, scene: _Scene, device, batch: int) -> tuple[np.ndarray, SceneTiming]:
    """Predictions [M, 3] (rows of queries.parquet's order) and the timing record of one scene."""
    import torch

    memory = _Memory(device)
    m = len(scene.query_id)
    pred = np.empty((m, 3), np.float32)
    views: dict[str, dict] = {}
    with torch.inference_mode():
        memory.start()
        _sync(device)
        t0 = time.perf_counter()
        state = runner.encode(scene)
        _sync(device)
        encoder_s = time.perf_counter() - t0
        decoder_s = 0.0
        if not runner.separable:  # a program's "encode" only holds the inputs; its forward is all decoder time
            decoder_s, encoder_s = encoder_s, 0.0
        for name, rows in _chunks(scene.view_id, batch):
            idx = torch.from_numpy(rows).to(device)
            queries = scene.queries_t.index_select(0, idx)
            t0 = time.perf_counter()
            out = runner.decode(state, queries, rows)
            _sync(device)
            dt = time.perf_counter() - t0
            pred[rows] = _check_output(out, len(rows), scene.scene_id, "queries")
            decoder_s += dt
            if name is not None:
                v = views.setdefault(name, {"decoder_s": 0.0, "queries": 0})
                v["decoder_s"] += dt
                v["queries"] += len(rows)
        peak = memory.peak()
        del state
    dev = device.type if device.index is None or device.type == "cpu" else f"{device.type}:{device.index}"
    if dev == "cuda":
        dev = "cuda:0"
    return pred, SceneTiming(encoder_s, decoder_s, peak, dev, m, views)


# --- the run -------------------------------------------------------------------------------------


def _device(name: str):
    import torch

    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise UsageError(f"unknown device {name!r}; choose cpu or cuda")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError("--device cuda was asked for but this torch sees no CUDA GPU; use --device cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and dev.index is None:
        dev = torch.device("cuda", torch.cuda.current_device())
    return dev


def hardware_block(device) -> dict:
    """submission.json's hardware: device, its name, its memory."""
    import psutil
    import torch

    if device.type == "cuda":
        props = torch.cuda.get_device_properties(device)
        return {"device": f"cuda:{device.index or 0}", "name": props.name, "memory_bytes": int(props.total_memory)}

    name = cpu_name()
    cores = os.cpu_count() or 1
    threads = torch.get_num_threads()
    return {"device": "cpu", "name": f"{name} ({cores} cores, {threads} torch threads)",
            "memory_bytes": int(psutil.virtual_memory().total)}


def _progress(config: EvaluateConfig) -> Progress:
    """The scene loop's reporter: ``gi-bench: ...`` lines to `config.progress` (default: stderr); quiet when it
    is False."""
    return Progress() if config.progress is False else LogProgress(config.progress)


def _partial_identity(runner: _Runner, info, config: EvaluateConfig, device) -> dict:
    return {"kind": EVAL_RUN_KIND, "version": EVAL_RUN_VERSION, "runner": runner.identity(),
            "manifest_sha256": info.manifest_sha256, "split": info.split, "device": str(device),
            "batch_queries": int(config.batch_queries), "name": config.name, "model_version": config.version}


def _prepare_out(out: Path, identity: dict, overwrite: bool) -> tuple[Path, set[str]]:
    """Create/inspect OUT; returns (.partial folder, scene ids already done there)."""
    partial = out / PARTIAL_DIR
    state_path = partial / RUN_STATE_NAME
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a folder; choose a folder for the submission")
    if out.is_dir():
        ours = {SUBMISSION_NAME, RESULTS_NAME, PARTIAL_DIR, "predictions.parquet"}
        foreign = sorted(p.name for p in out.iterdir()
                         if p.name not in ours and not p.name.startswith((TEMP_PREFIX, TRASH_PREFIX, IMAGES_PREFIX)))
        if foreign:
            raise UsageError(f"--out {str(out)!r} holds files that gi-bench evaluate did not write "
                             f"({', '.join(foreign[:3])}); choose a new or empty folder (other files are never "
                             "replaced)")
        _remove_dead_scratch(out)
        # A submission.json beside a kept run state is a run killed after writing it (before scoring or the
        # clean-up): the same command finishes it.
        if (out / SUBMISSION_NAME).exists() and not overwrite and not state_path.is_file():
            raise UsageError(f"--out {str(out)!r} already holds a finished submission; pass --overwrite to replace it "
                             "or choose another folder")
        if overwrite:
            for name in (SUBMISSION_NAME, RESULTS_NAME, "predictions.parquet"):
                (out / name).unlink(missing_ok=True)
            for images in out.glob(f"{IMAGES_PREFIX}*"):
                shutil.rmtree(images, ignore_errors=True)
            shutil.rmtree(partial, ignore_errors=True)
    done: set[str] = set()
    if state_path.is_file():
        try:
            previous = json.loads(state_path.read_text())
        except (OSError, ValueError):
            previous = None
        if previous != identity:
            raise UsageError(f"{str(out)!r} holds an unfinished evaluation of another model, dataset, split or "
                             "settings; rerun that command to finish it, or pass --overwrite to start afresh")
        for p in partial.glob("*.json"):
            if p.name != RUN_STATE_NAME and (partial / f"{p.stem}.npz").is_file():
                done.add(p.stem)
    else:
        partial.mkdir(parents=True, exist_ok=True)
        atomic_write_text(state_path, json.dumps(identity, indent=1, sort_keys=True))
    return partial, done


def _remove_dead_scratch(out: Path) -> None:
    """Remove the ``.tmp-*`` / ``.trash-*`` entries of OUT whose writer has died (a killed run's leftovers)."""
    for p in out.iterdir():
        if p.name.startswith((TEMP_PREFIX, TRASH_PREFIX)) and not scratch_owner_alive(p.name):
            discard(p)


def _save_partial(partial: Path, sid: str, pred: np.ndarray, query_id: np.ndarray, timing: SceneTiming) -> None:
    buf = io.BytesIO()
    np.savez(buf, query_id=query_id.astype(np.uint32), irradiance=pred)
    atomic_write_bytes(partial / f"{sid}.npz", buf.getvalue())  # before the json: the json marks it done
    record = timing.to_submission()
    record["wall_s"] = timing.wall_s
    atomic_write_text(partial / f"{sid}.json", json.dumps(record, indent=1, sort_keys=True))


def _load_partial(partial: Path, sid: str) -> tuple[np.ndarray, np.ndarray, dict]:
    try:
        with np.load(partial / f"{sid}.npz") as z:
            qid, irr = z["query_id"], z["irradiance"]
        record = json.loads((partial / f"{sid}.json").read_text())
    except (OSError, ValueError, KeyError) as exc:
        raise UsageError(f"the kept result of scene {sid} in {str(partial)!r} is unreadable ({exc}); pass "
                         "--overwrite to start afresh") from None
    return qid, irr, record


def _dataset_block(info) -> dict:
    m = info.manifest
    return {"format_version": m.format_version, **info.hashes(), "preset": m.preset,
            "seed": int(m.seed), "num_scenes": int(m.num_scenes), "split": info.split}


def run_evaluate(config: EvaluateConfig) -> EvaluateReport:
    """Run `config.model` on every scene of the split and write the submission (see the module docstring)."""
    import torch

    from gi_bench.dataset.torch_data import open_split

    if config.batch_queries < 1:
        raise UsageError(f"--batch-queries must be at least 1, got {config.batch_queries}")
    started = time.perf_counter()
    data = Path(config.data).expanduser().absolute()
    out = Path(config.out).expanduser().absolute()
    info = open_split(data, config.split, require_ground_truth=False)
    device = _device(config.device)
    runner = open_runner(config.model, data, device, config.constant_value)
    if isinstance(runner, _OracleRunner) and info.manifest.ground_truth != "included":
        raise UsageError(f"dataset {str(data)!r} has no ground truth ({info.manifest.ground_truth}), so the oracle "
                         "cannot run; evaluate the oracle on a dataset generated with references")
    identity = _partial_identity(runner, info, config, device)
    partial, done = _prepare_out(out, identity, config.overwrite)
    resumed = len(done & set(info.scene_ids))
    progress = _progress(config)
    if resumed:
        progress.line(f"resuming: {resumed} of {len(info.scene_ids)} scenes already evaluated in {str(out)!r}")

    total = len(info.scene_ids)
    for k, sid in enumerate(info.scene_ids, 1):
        if sid in done:
            continue
        t0 = time.perf_counter()
        scene = _load_scene(data, sid, device)
        pred, timing = run_scene(runner, scene, device, config.batch_queries)
        timing.wall_s = time.perf_counter() - t0
        _save_partial(partial, sid, pred, scene.query_id, timing)
        progress.line(f"{bar(k, total)} {sid}: {timing.queries} queries, encoder {timing.encoder_s:.3f} s, "
                      f"decoder {timing.decoder_s:.3f} s, peak {timing.peak_memory_bytes / 2**20:.1f} MiB")
        del scene, pred

    # Assemble the submission from the kept scenes.
    scene_ids, query_ids, irr, timings = [], [], [], {}
    for sid in info.scene_ids:
        qid, values, record = _load_partial(partial, sid)
        scene_ids.append(np.full(len(qid), sid, dtype=object))
        query_ids.append(qid)
        irr.append(values)
        timings[sid] = record
    wall_scenes = sum(float(t.pop("wall_s", 0.0)) for t in timings.values())
    pred_block = write_predictions(out / "predictions.parquet", np.concatenate(scene_ids), np.concatenate(query_ids),
                                   np.concatenate(irr))
    enc = float(sum(t["encoder_s"] for t in timings.values()))
    dec = float(sum(t["decoder_s"] for t in timings.values()))
    peak = int(max(t["peak_memory_bytes"] for t in timings.values()))
    model_block = runner.model_block()
    if config.name:
        model_block["name"] = config.name
    if config.version:
        model_block["version"] = config.version
    notes = []
    if not runner.separable:
        notes.append(f"{runner.kind} program: encoder and decoder cannot be timed apart; the whole forward of every "
                     f"chunk of {config.batch_queries} queries is counted as decoder time (encoder_s = 0)")

    submission = {
        "schema_version": "1.0", "kind": "gi-bench-submission",
        "created_utc": utc_now(precise=False),
        "model": model_block, "training_data": runner.training_block(), "hardware": hardware_block(device),
        "timings": {"scenes": timings, "total": {"encoder_s": enc, "decoder_s": dec,
                                                 "wall_s": wall_scenes, "peak_memory_bytes": peak}},
        "dataset": _dataset_block(info), "predictions": pred_block,
    }
    if notes:
        submission["notes"] = "; ".join(notes)
    atomic_write_text(out / SUBMISSION_NAME, json.dumps(submission, indent=1, sort_keys=False) + "\n")
    problems = validate_submission(out, data)
    if problems:  # our own output must be valid; anything else is a bug worth a loud message
        raise RuntimeError(f"gi-bench wrote an invalid submission ({len(problems)} problems, first: {problems[0]})")
    del torch

    report = EvaluateReport(out=out, scenes=total, resumed=resumed, rows=pred_block["rows"], encoder_s=enc,
                            decoder_s=dec, wall_s=time.perf_counter() - started, peak_memory_bytes=peak)
    if config.score and info.manifest.ground_truth == "included":
        from gi_bench.benchmark.score import ScoreConfig, score_submission

        scored = score_submission(ScoreConfig(submission=out, data=data, out=out / "results.json",
                                              images=config.images, overwrite=True))
        report.results, report.table = scored.results, scored.table()
    # Only now is the run finished: until here a kill leaves .partial/ and the same command completes the run.
    discard(partial)
    _remove_dead_scratch(out)
    fsync_dir(out)
    return report


def submission_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
