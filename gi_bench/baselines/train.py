"""`train(config)`: fit a registered model on a dataset's train split and write a self-describing checkpoint.

What it produces: the checkpoint at ``config.out`` (see `gi_bench.baselines.checkpoint`; written
atomically every `checkpoint_every` steps and at the end, with resume state), and a CSV log
(``log.csv`` next to it unless `log_csv` is given: step, lr, train_loss, grad_norm, val_loss,
val_psnr_log1p, wall_s; val columns are filled every `val_every` steps).

Training, as published for the light transport embedding:

- loss per scene, with the prediction p and target t tone-mapped by log(1+x):
  ``L = ‖log1p(p) − log1p(t)‖₂ / (‖stopgrad(log1p(p))‖₂ + 0.01)`` over the scene's query chunk
  (all q×3 values); the step loss is the mean of L over the step's scenes (so it splits exactly
  over data-parallel ranks holding equal numbers of scenes);
- AdamW, learning rate linear warm-up from lr/warmup to lr over `warmup_steps`, then cosine down
  to `min_lr` at `steps`; gradient-norm clipping; bf16 autocast on CUDA only (CPU runs in fp32);
- `scenes_per_step` scenes (global, over all ranks) × `queries_per_scene` queries per step,
  drawn by `gi_bench.dataset.torch_data.TrainBatches` as a pure function of (seed, step).

Augmentation (`augment`, ``gi-bench train --augment``), on the training path only (validation and the
best-constant baseline never augment):

- ``"none"`` (default): the batches reach the model exactly as `TrainBatches` reads them;
- ``"rigid"``: each scene of a step (scene points and that scene's query chunk alike) is moved by a
  random rigid motion that leaves irradiance unchanged, so the targets are kept: a rotation about the
  up axis (+Z) by an angle uniform in [0, 2π), preceded with probability 1/2 by the mirror x -> −x (a
  reflection of the whole scene is a physical symmetry of light transport). Positions (columns 0:3)
  and normals (3:6) are transformed, albedo and emission are not. The motion fixes the centre of the
  scene points' xy bounding box, so coordinates stay where they were; a random translation is left out
  on purpose, since every model normalises positions by the scene's box (centre and half-extent) and
  would cancel it. The motion is a pure function of (seed, step, slot of the scene in the step), see
  `rigid_motion`, so it is the same for any number of ranks and after a resume.

Exact resume: the data of a step depends only on (seed, step), the global torch RNG is reseeded
from (seed, step, rank) before each step, and the checkpoint holds the optimizer state and the
step (the learning rate is a pure function of the step). So continuing from the checkpoint of
step k gives bit-identical weights to the uninterrupted run (tested on CPU).

Validation metrics on the val split (of `val_data`, a second dataset folder, when given: the v1 benchmark makes one
folder per split; else of `data`), every `val_every` steps and at the end, each a mean over
scenes of the scene's value on its (capped, fixed) query subset:
- ``val_loss``: the training loss L above;
- ``val_psnr_log1p``: ``10·log10(peak² / MSE)`` with MSE the mean squared difference of the log1p
  values and peak = max of the scene's log1p targets (dB, higher is better).
For comparison the best constant predictor is scored the same way: the per-channel mean of the
log1p train targets, mapped back (the constant that minimises the log1p MSE on train).

Data parallel: under ``torchrun`` (RANK / WORLD_SIZE / LOCAL_RANK in the environment) every process
takes its share of each step's scenes, gradients are averaged by DDP (gloo on CPU, nccl on CUDA),
validation scenes are split over ranks and the sums all-reduced; only rank 0 writes files.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import os
import platform
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from gi_bench import __version__
from gi_bench.baselines.checkpoint import model_from_payload, read_checkpoint, save_checkpoint
from gi_bench.baselines.registry import build_model, make_config, model_entry
from gi_bench.errors import GiBenchError, UsageError
from gi_bench.files import atomic_write_text, check_writable_location
from gi_bench.progress import Progress, auto_progress
from gi_bench.timestamps import utc_now

LOG_COLUMNS = ("step", "lr", "train_loss", "grad_norm", "val_loss", "val_psnr_log1p", "wall_s")
# Fields that decide the weights: a resumed run must use the checkpoint's values.
_RESUME_FIELDS = ("model", "preset", "model_overrides", "steps", "lr", "min_lr", "warmup_steps", "weight_decay",
                  "betas", "grad_clip", "scenes_per_step", "queries_per_scene", "seed", "amp", "include_views",
                  "augment")
# What a checkpoint written before a field existed was trained with (its weights_key lacks the field).
_RESUME_DEFAULTS = {"augment": "none"}
AUGMENTATIONS = ("none", "rigid")
# Seed-stream word of the augmentation draws, apart from torch_data's scene / query / eval streams (0, 1, 2).
_STREAM_AUGMENT = 0x617567


@dataclass
class TrainConfig:
    """Everything `train` needs; the CLI fills it from ``gi-bench train`` arguments."""

    data: str
    model: str
    out: str
    val_data: str | None = None  # the dataset whose val split is scored (default: `data`)
    preset: str | None = None
    model_overrides: dict = field(default_factory=dict)
    steps: int = 1000
    lr: float = 2e-4
    min_lr: float = 1e-6
    warmup_steps: int | None = None  # default: 5 % of steps
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.999)
    grad_clip: float = 1.0  # max gradient norm; 0 turns clipping off
    scenes_per_step: int = 3
    queries_per_scene: int = 8192
    val_every: int = 500  # 0: never (then no val split is needed)
    val_queries_per_scene: int | None = 65536
    checkpoint_every: int = 1000
    log_every: int = 10
    seed: int = 0
    device: str = "auto"  # "auto" | "cpu" | "cuda"
    amp: bool = True  # bf16 autocast, CUDA only
    resume: bool = False
    overwrite: bool = False
    stop_after: int | None = None  # stop (with a resumable checkpoint) once this many steps are done
    time_limit_s: float | None = None  # stop (with a resumable checkpoint) after the first step past this wall time
    num_workers: int = 0  # DataLoader worker processes reading scenes ahead
    cache_scenes: int = 4
    include_views: bool = False  # also train on the view raster queries (see gi_bench.dataset.torch_data)
    augment: str = "none"  # one of AUGMENTATIONS: "rigid" moves each training scene rigidly (module docstring)
    log_csv: str | None = None
    command: str | None = None  # the command line, recorded in the checkpoint
    progress: bool | None = None  # None: a bar when stderr is a terminal

    def resolved_warmup(self) -> int:
        return max(1, self.steps // 20) if self.warmup_steps is None else int(self.warmup_steps)

    def log_path(self) -> Path:
        return Path(self.log_csv) if self.log_csv else Path(self.out).with_name("log.csv")

    def validate(self) -> list[str]:
        """Every problem of the numbers (paths and the dataset are checked by `train`)."""
        p = []

        def positive_int(name, value, minimum=1):
            if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
                p.append(f"{name} must be an integer >= {minimum}, got {value!r}")

        positive_int("steps", self.steps)
        positive_int("scenes_per_step", self.scenes_per_step)
        positive_int("queries_per_scene", self.queries_per_scene)
        positive_int("val_every", self.val_every, 0)
        positive_int("checkpoint_every", self.checkpoint_every)
        positive_int("log_every", self.log_every)
        positive_int("seed", self.seed, 0)
        positive_int("num_workers", self.num_workers, 0)
        positive_int("cache_scenes", self.cache_scenes)
        if self.val_queries_per_scene is not None:
            positive_int("val_queries_per_scene", self.val_queries_per_scene)
        if self.warmup_steps is not None:
            positive_int("warmup_steps", self.warmup_steps, 0)
        if self.stop_after is not None:
            positive_int("stop_after", self.stop_after)
        if self.time_limit_s is not None and (not isinstance(self.time_limit_s, int | float)
                                              or not math.isfinite(self.time_limit_s) or self.time_limit_s <= 0):
            p.append(f"time_limit_s must be a finite number of seconds > 0, got {self.time_limit_s!r}")
        for name in ("lr", "min_lr", "weight_decay", "grad_clip"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                p.append(f"{name} must be a finite number >= 0, got {v!r}")
        if isinstance(self.lr, int | float) and self.lr <= 0:
            p.append(f"lr must be > 0, got {self.lr!r}")
        if isinstance(self.lr, int | float) and isinstance(self.min_lr, int | float) and self.min_lr > self.lr:
            p.append(f"min_lr ({self.min_lr}) must not exceed lr ({self.lr})")
        if len(self.betas) != 2 or not all(0 <= b < 1 for b in self.betas):
            p.append(f"betas must be two numbers in [0, 1), got {self.betas!r}")
        if self.augment not in AUGMENTATIONS:
            p.append(f"augment must be one of {', '.join(AUGMENTATIONS)}, got {self.augment!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            p.append(f"device must be auto, cpu or cuda, got {self.device!r}")
        if self.resume and self.overwrite:
            p.append("--resume and --overwrite contradict each other; choose one")
        return p

    def weights_key(self) -> dict:
        d = dataclasses.asdict(self)
        key = {k: d[k] for k in _RESUME_FIELDS}
        key["betas"] = list(key["betas"])
        key["warmup_steps"] = self.resolved_warmup()
        return key


def learning_rate(config: TrainConfig, step: int) -> float:
    """The learning rate of optimizer step `step` (0-based): linear warm-up, then cosine to min_lr."""
    warmup = config.resolved_warmup()
    if step < warmup:
        return config.lr * (step + 1) / warmup
    t = min(1.0, (step - warmup) / max(1, config.steps - warmup))
    return config.min_lr + (config.lr - config.min_lr) * 0.5 * (1.0 + math.cos(math.pi * t))


def _loss_fn():
    from gi_bench.baselines.losses import relative_l2_log_loss

    return relative_l2_log_loss


def psnr_log1p(pred, target) -> float:
    """10·log10(peak² / MSE) of log1p values, peak = max log1p(target); +inf when identical (dB)."""
    import torch

    out, tgt = torch.log1p(pred.double().clamp_min(0)), torch.log1p(target.double().clamp_min(0))
    mse = float(torch.mean((out - tgt) ** 2))
    peak = float(tgt.max())
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(max(peak, 1e-12) ** 2 / mse)


# ----------------------------------------------------------------------------------------------
# distributed helpers


@dataclass
class _Dist:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    enabled: bool = False

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def detect_distributed() -> _Dist:
    """The torchrun environment (RANK / WORLD_SIZE / LOCAL_RANK), or a single process."""
    try:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", str(rank)))
    except ValueError:
        raise UsageError("RANK / WORLD_SIZE / LOCAL_RANK must be integers; launch with torchrun") from None
    if world < 1 or not 0 <= rank < world:
        raise UsageError(f"RANK={rank} is not in [0, WORLD_SIZE={world}); launch with torchrun")
    return _Dist(rank=rank, world_size=world, local_rank=local, enabled=world > 1)


def _all_reduce_sum(values: list[float], dist_info: _Dist, device) -> list[float]:
    if not dist_info.enabled:
        return values
    import torch
    import torch.distributed as dist

    t = torch.tensor(values, dtype=torch.float64, device=device)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t.tolist()


# ----------------------------------------------------------------------------------------------
# evaluation


def evaluate(model, info, max_queries: int | None, device, dist_info: _Dist | None = None) -> dict:
    """Mean per-scene val loss and PSNR (log1p) of `model` over the split `info` (see module docstring)."""
    import torch

    from gi_bench.dataset.torch_data import eval_scenes

    dist_info = dist_info or _Dist()
    loss_fn = _loss_fn()
    was_training = model.training
    model.eval()
    sums = [0.0, 0.0, 0.0, 0.0]  # loss, psnr, scenes, queries
    with torch.no_grad():
        for sb in eval_scenes(info, max_queries, dist_info.rank, dist_info.world_size):
            sb = sb.to(device)
            pred = _forward(model, sb).float()
            sums[0] += float(loss_fn(pred, sb.target))
            sums[1] += min(psnr_log1p(pred, sb.target), 1e6)
            sums[2] += 1
            sums[3] += len(sb.queries)
    model.train(was_training)
    loss, psnr, n, q = _all_reduce_sum(sums, dist_info, device)
    if n == 0:
        return {"loss": math.nan, "psnr_log1p": math.nan, "scenes": 0, "queries": 0}
    return {"loss": loss / n, "psnr_log1p": psnr / n, "scenes": int(n), "queries": int(q)}


def best_constant(train_info, max_scenes: int = 32, max_queries: int | None = 65536) -> list[float]:
    """expm1 of the per-channel mean log1p target over (up to `max_scenes` of) the train scenes."""
    import numpy as np

    from gi_bench.dataset.torch_data import SplitInfo, eval_scenes

    head = SplitInfo(train_info.root, train_info.split, train_info.manifest, train_info.manifest_sha256,
                     train_info.scene_ids[:max_scenes])
    total, count = np.zeros(3), 0
    for sb in eval_scenes(head, max_queries):
        total += np.log1p(sb.target.double().numpy()).sum(axis=0)
        count += len(sb.target)
    return [float(v) for v in np.expm1(total / max(count, 1))]


def constant_baseline(train_info, val_info, max_queries, device, dist_info=None) -> dict:
    """Val scores of the best constant irradiance (see `best_constant`)."""
    import torch

    from gi_bench.baselines.constant import ConstantConfig, ConstantIrradiance, _inverse_softplus

    value = best_constant(train_info)
    model = ConstantIrradiance(ConstantConfig())
    with torch.no_grad():
        model.raw.copy_(torch.tensor([_inverse_softplus(max(v, 1e-6)) for v in value]))
    scores = evaluate(model.to(device), val_info, max_queries, device, dist_info)
    return {"irradiance": value, **scores}


# ----------------------------------------------------------------------------------------------
# logs


def _write_log(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=LOG_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in LOG_COLUMNS})
    atomic_write_text(path, buf.getvalue())


# ----------------------------------------------------------------------------------------------
# the run


@dataclass
class TrainResult:
    checkpoint: Path
    log_csv: Path
    steps_done: int
    complete: bool
    val: dict | None
    constant_baseline: dict | None
    wall_s: float
    training: dict

    def summary_line(self) -> str:
        v = self.val or {}
        b = self.constant_baseline or {}
        state = "complete" if self.complete else "stopped (resume with --resume)"
        scores = (f"; val loss {v['loss']:.4f}, PSNR(log1p) {v['psnr_log1p']:.2f} dB "
                  f"(best constant: {b.get('loss', math.nan):.4f}, {b.get('psnr_log1p', math.nan):.2f} dB)"
                  if v else "")
        peak = self.training.get("peak_memory_bytes")
        memory = f", peak memory {peak / 2**20:.0f} MiB" if peak else ""
        return (f"trained {self.training.get('model')} for {self.steps_done} steps ({state}) in "
                f"{self.wall_s:.1f} s{memory}{scores}; checkpoint {str(self.checkpoint)!r}, log {str(self.log_csv)!r}")


def _resolve_device(config: TrainConfig, dist_info: _Dist):
    import torch

    want = config.device
    if want == "auto":
        want = "cuda" if torch.cuda.is_available() else "cpu"
    if want == "cuda":
        if not torch.cuda.is_available():
            raise UsageError("--device cuda was asked for but torch sees no CUDA device (this torch is "
                             f"{torch.__version__}); use --device cpu or install a CUDA build of torch")
        return torch.device("cuda", dist_info.local_rank % torch.cuda.device_count())
    return torch.device("cpu")


def _check_output(config: TrainConfig) -> None:
    out = Path(config.out)
    if out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a folder; give the checkpoint file path, "
                         f"e.g. {str(out / 'model.pt')!r}")
    problem = check_writable_location(out.parent)
    if problem:
        raise UsageError(problem.replace("--out", "the checkpoint folder"))
    if config.resume and not out.exists():
        raise UsageError(f"--resume: {str(out)!r} does not exist, so there is nothing to resume; "
                         "drop --resume to start a new run")
    if out.exists() and not (config.resume or config.overwrite):
        raise UsageError(f"{str(out)!r} already exists; pass --resume to continue that run or --overwrite to "
                         "start over")
    log = config.log_path()
    if log.is_dir():
        raise UsageError(f"the log path {str(log)!r} is a folder; give --log-csv a file path")


def _resume_state(config: TrainConfig, data_identity: dict) -> dict:
    """The checked resume state of the checkpoint at config.out."""
    data = read_checkpoint(config.out)
    name = data["model_name"]
    if name != config.model:
        raise UsageError(f"--resume: {config.out!r} is a checkpoint of model {name!r}, not {config.model!r}; "
                         f"pass --model {name} or choose another --out")
    resume = data.get("resume")
    if not isinstance(resume, dict) or "optimizer" not in resume:
        raise UsageError(f"--resume: {config.out!r} holds no resume state (a released model file); "
                         "resume from the training checkpoint, or start a new run with --overwrite")
    saved = {**_RESUME_DEFAULTS, **resume.get("weights_key", {})}
    mine = config.weights_key()
    diff = [f"{k}={saved.get(k)!r} (now {mine[k]!r})" for k in mine if saved.get(k) != mine[k]]
    if diff:
        raise UsageError(f"--resume: the checkpoint was trained with {', '.join(diff)}; resume with the same "
                         "settings (or start a new run with --overwrite)")
    trained_on = data["training"].get("dataset", {})
    old = trained_on.get("manifest_sha256")
    if old != data_identity["manifest_sha256"]:
        inputs = trained_on.get("inputs_sha256")
        if inputs is None or inputs != data_identity.get("inputs_sha256"):
            raise UsageError(f"--resume: the checkpoint was trained on another dataset (manifest sha256 {old}); "
                             f"resume on {trained_on.get('path')!r} or start over")
        # The same scenes and queries, regenerated elsewhere: the references are other Monte Carlo estimates
        # (Mitsuba's arithmetic follows the host), so training goes on, no longer bit-identical to one run.
        data["resumed_on_regenerated_references"] = True
    return data


def train(config: TrainConfig, dist_info: _Dist | None = None) -> TrainResult:
    """Train `config.model` on `config.data` (see the module docstring). Everything is checked before
    anything is written; bad input raises `UsageError`."""
    problems = config.validate()
    if problems:
        raise UsageError("; ".join(problems))

    model_entry(config.model)
    dist_info = dist_info or detect_distributed()
    from gi_bench.dataset.torch_data import TrainBatches, open_split

    train_info = open_split(config.data, "train")
    val_info = open_split(config.val_data or config.data, "val") if config.val_every else None
    if config.scenes_per_step % dist_info.world_size:
        raise UsageError(f"--scenes-per-step {config.scenes_per_step} cannot be split evenly over "
                         f"{dist_info.world_size} processes; choose a multiple of {dist_info.world_size}")
    model_config = make_config(config.model, config.preset, config.model_overrides)
    _check_output(config)
    device = _resolve_device(config, dist_info)
    resume = _resume_state(config, train_info.identity()) if config.resume else None
    if config.stop_after is not None and resume is not None and config.stop_after <= resume["resume"]["step"]:
        raise UsageError(f"--stop-after {config.stop_after} is not after the checkpoint's step "
                         f"{resume['resume']['step']}; give a later step")

    import torch

    if dist_info.enabled:
        import torch.distributed as dist

        if not dist.is_initialized():
            backend = "nccl" if device.type == "cuda" else "gloo"
            if device.type == "cuda":
                torch.cuda.set_device(device)
            dist.init_process_group(backend=backend)
    try:
        torch.manual_seed(config.seed)
        if resume is None:
            model = build_model(config.model, config=model_config)
        else:
            model = model_from_payload(resume, source=repr(config.out))
        model.to(device)
        model.train()
        net = model
        if dist_info.enabled:
            from torch.nn.parallel import DistributedDataParallel

            net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
        optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, betas=tuple(config.betas),
                                      weight_decay=config.weight_decay)
        start, rows, wall_before = 0, [], 0.0
        if resume is not None and resume.get("resumed_on_regenerated_references") and dist_info.is_main:
            sys.stderr.write("gi-bench: resuming on the same train inputs with references regenerated on another "
                             "machine (another manifest); the run goes on, no longer bit-identical to one "
                             "uninterrupted run\n")
        if resume is not None:
            state = resume["resume"]
            optimizer.load_state_dict(state["optimizer"])
            start, rows, wall_before = int(state["step"]), list(state.get("log_rows", [])), float(state["wall_s"])
            rows = [r for r in rows if r["step"] <= start]
            torch.set_rng_state(state["rng"]["torch"])
        stop = config.steps if config.stop_after is None else min(config.steps, config.stop_after)

        batches = TrainBatches(config.data, "train", config.scenes_per_step, config.queries_per_scene, config.seed,
                               dist_info.rank, dist_info.world_size, config.cache_scenes, info=train_info,
                               include_views=config.include_views)
        from gi_bench.dataset.torch_data import StepStream

        loader = torch.utils.data.DataLoader(StepStream(batches, start, stop), batch_size=None,
                                             num_workers=config.num_workers, collate_fn=_identity)
        use_amp = config.amp and device.type == "cuda"
        loss_fn = _loss_fn()
        params = [p for p in model.parameters() if p.requires_grad]
        # None: a bar when stderr is a terminal; ranks other than the main one are quiet
        progress = auto_progress(config.progress, unit="step", desc=None) if dist_info.is_main else Progress()
        progress.start(config.steps, start)
        baseline = (constant_baseline(train_info, val_info, config.val_queries_per_scene, device, dist_info)
                    if val_info is not None else None)
        if baseline is not None:
            progress.line(f"best constant irradiance {[round(v, 4) for v in baseline['irradiance']]}: val loss "
                          f"{baseline['loss']:.4f}, PSNR(log1p) {baseline['psnr_log1p']:.2f} dB")
        t0 = time.perf_counter()
        last_val = None
        for r in reversed(rows):
            if r.get("val_loss") is not None:
                last_val = {"loss": r["val_loss"], "psnr_log1p": r["val_psnr_log1p"]}
                break

        def wall() -> float:
            return wall_before + time.perf_counter() - t0

        def training_record(step: int) -> dict:
            return _training_record(config, train_info, step, wall(), last_val, baseline, device, dist_info,
                                    use_amp, model_config, val_info)

        def save(step: int) -> None:
            if not dist_info.is_main:
                return
            resume_state = {
                "step": step, "optimizer": optimizer.state_dict(),
                "scheduler": {"kind": "linear-warmup-cosine", "step": step, "lr": learning_rate(config, step)},
                "rng": {"torch": torch.get_rng_state()},
                "weights_key": config.weights_key(), "log_rows": rows, "wall_s": wall(),
            }
            save_checkpoint(config.out, model, config.model, training_record(step), resume_state)
            _write_log(config.log_path(), rows)

        step = start
        for batch in loader:
            lr = learning_rate(config, step)
            for g in optimizer.param_groups:
                g["lr"] = lr
            # reseeded per step (not carried), so dropout & co. are a function of (seed, step, rank): exact resume
            torch.manual_seed(hash_seed(config.seed, step, dist_info.rank))
            optimizer.zero_grad(set_to_none=True)
            total = torch.zeros((), dtype=torch.float64, device=device)
            slots = batches.slots(step)
            for i, sb in enumerate(batch):
                if config.augment == "rigid":
                    sb = augment_rigid(sb, rigid_motion(config.seed, step, slots[i]))
                sb = sb.to(device)
                sync = contextlib.nullcontext() if (net is model or i == len(batch) - 1) else net.no_sync()
                with sync:
                    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
                        pred = _forward(net, sb)
                    loss = loss_fn(pred.float(), sb.target)
                    (loss / len(batch)).backward()
                total += loss.detach().double()
            if config.grad_clip > 0:
                grad_norm = float(torch.nn.utils.clip_grad_norm_(params, config.grad_clip))
            else:
                grad_norm = float(torch.linalg.vector_norm(
                    torch.stack([p.grad.norm() for p in params if p.grad is not None])))
            if not math.isfinite(grad_norm):
                raise GiBenchError(f"training diverged at step {step + 1} (non-finite gradient norm); lower --lr "
                                   "or check the dataset for bad values")
            optimizer.step()
            step += 1
            # out of time: this step is the last, with a log row and a resumable checkpoint
            out_of_time = config.time_limit_s is not None and time.perf_counter() - t0 >= config.time_limit_s
            if config.time_limit_s is not None and dist_info.enabled:  # every rank stops at the same step
                out_of_time = _all_reduce_sum([float(out_of_time)], dist_info, device)[0] > 0
            row = None
            if step % config.log_every == 0 or step == stop or out_of_time or \
                    (config.val_every and step % config.val_every == 0):
                (loss_sum,) = _all_reduce_sum([float(total)], dist_info, device)
                train_loss = loss_sum / config.scenes_per_step
                row = {"step": step, "lr": lr, "train_loss": train_loss, "grad_norm": grad_norm,
                       "val_loss": None, "val_psnr_log1p": None}
            if val_info is not None and (step % config.val_every == 0 or step == config.steps):
                last_val = evaluate(model, val_info, config.val_queries_per_scene, device, dist_info)
                row["val_loss"], row["val_psnr_log1p"] = last_val["loss"], last_val["psnr_log1p"]
                progress.line(f"step {step}/{config.steps}: train loss {row['train_loss']:.4f}, val loss "
                              f"{last_val['loss']:.4f}, PSNR(log1p) {last_val['psnr_log1p']:.2f} dB")
            if row is not None:
                row["wall_s"] = round(wall(), 3)
                rows.append(row)
            progress.step(f"loss={row['train_loss']:.4f}" if row else None)
            if step % config.checkpoint_every == 0 or step == stop or out_of_time:
                save(step)
            if out_of_time:
                break
        if step == start:  # nothing to do (already at the target step): still leave a complete record
            save(step)
        progress.close()
        record = training_record(step)
        result = TrainResult(checkpoint=Path(config.out), log_csv=config.log_path(), steps_done=step,
                             complete=step >= config.steps, val=last_val, constant_baseline=baseline,
                             wall_s=wall(), training=record)
        if dist_info.enabled:
            import torch.distributed as dist

            dist.barrier()  # rank 0's files are complete before any rank reports success
        return result
    finally:
        if dist_info.enabled:
            import torch.distributed as dist

            if dist.is_initialized():
                dist.destroy_process_group()


def _forward(net, sb):
    """net(scene points, queries), with a model's refusal of the data named as a dataset problem."""
    from gi_bench.baselines.common import ModelInputError

    try:
        return net(sb.scene_points, sb.queries)
    except ModelInputError as exc:
        raise UsageError(f"scene {sb.scene_id} does not fit the model ({exc}); choose a smaller model config "
                         "(--config) or regenerate the dataset with more scene points") from None


def _identity(batch):
    return batch


def rigid_motion(seed: int, step: int, slot: int):
    """The orthogonal 3×3 matrix M = R_z(θ)·diag(±1, 1, 1) (float64 numpy) of `augment="rigid"` for scene slot
    `slot` of global step `step`: θ uniform in [0, 2π), the mirror x -> −x with probability 1/2 (det M = −1).
    A pure function of (seed, step, slot)."""
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_AUGMENT, int(step), int(slot)]))
    angle = rng.uniform(0.0, 2.0 * math.pi)
    mirror = rng.random() < 0.5
    c, s = math.cos(angle), math.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rotation @ np.diag([-1.0 if mirror else 1.0, 1.0, 1.0])


def augment_rigid(sb, matrix):
    """`sb` (a `SceneBatch`) moved by the orthogonal `matrix` M [3, 3] about the centre c of the xy bounding box of
    its (finite) scene point positions (z of c is 0): p -> c + M·(p − c), n -> M·n for the scene points and the
    queries alike; other columns, targets and ids are kept. New tensors (the input shares memory with the scene
    cache); computed in float64 with elementwise products only, so the result is bit-reproducible."""
    import torch

    from gi_bench.dataset.torch_data import SceneBatch

    m = torch.as_tensor(matrix, dtype=torch.float64)
    if m.shape != (3, 3):
        raise ValueError(f"augment_rigid needs a 3x3 matrix, got shape {tuple(m.shape)}")
    xy = sb.scene_points[:, :2].double()
    xy = xy[torch.isfinite(xy).all(dim=1)]
    pivot = torch.zeros(3, dtype=torch.float64)
    if len(xy):
        pivot[:2] = (xy.amin(dim=0) + xy.amax(dim=0)) / 2

    def move(x):
        out = x.clone()
        p = x[:, 0:3].double() - pivot
        n = x[:, 3:6].double()
        out[:, 0:3] = ((p[:, None, :] * m).sum(dim=-1) + pivot).to(x.dtype)  # [k, 3]: Σ_j M_ij p_j
        out[:, 3:6] = (n[:, None, :] * m).sum(dim=-1).to(x.dtype)
        return out

    return SceneBatch(sb.scene_id, move(sb.scene_points), move(sb.queries), sb.target, sb.query_id)


def peak_memory_bytes(device) -> int | None:
    """The process's peak memory so far: on CUDA the tensors' high-water mark (`torch.cuda.max_memory_allocated`),
    on the CPU the peak resident set size (``VmHWM``, Linux); None where neither can be read."""
    import torch

    if getattr(device, "type", str(device)) == "cuda":
        return int(torch.cuda.max_memory_allocated(device))
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def hash_seed(*words: int) -> int:
    """A 63-bit seed from integers (stable across processes and Python versions, unlike hash())."""
    import numpy as np

    return int(np.random.SeedSequence([int(w) for w in words]).generate_state(2, np.uint32).view(np.uint64)[0]
               >> np.uint64(1))


def _training_record(config: TrainConfig, train_info, step: int, wall_s: float, val, baseline, device,
                     dist_info: _Dist, use_amp: bool, model_config, val_info=None) -> dict:
    import torch

    dev = str(device)
    if device.type == "cuda":
        dev = f"{dev} ({torch.cuda.get_device_name(device)})"
    cfg = dataclasses.asdict(config)
    cfg["betas"] = list(cfg["betas"])
    return {
        "command": config.command or " ".join(shlex.quote(a) for a in sys.argv),
        "dataset": train_info.identity(),
        "val_dataset": val_info.identity() if val_info is not None else None,
        "model": config.model,
        "preset": config.preset,
        "seed": config.seed,
        "augment": config.augment,
        "steps": step,
        "target_steps": config.steps,
        "complete": step >= config.steps,
        "wall_s": round(wall_s, 3),
        "peak_memory_bytes": peak_memory_bytes(device),
        "val": dict(val) if val else None,
        "constant_baseline": dict(baseline) if baseline else None,
        "device": dev,
        "world_size": dist_info.world_size,
        "precision": "bf16-autocast" if use_amp else "fp32",
        "torch_version": torch.__version__,
        "gi_bench_version": __version__,
        "python_version": platform.python_version(),
        "train_config": cfg,
        "finished_utc": utc_now(precise=False),
    }
