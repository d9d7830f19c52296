"""`gi-bench train --augment rigid`: the per-scene rigid motion (rigid, about +Z, mirrored half the time, a pure
function of (seed, step, slot)), that it reaches the model on the training path only, that ``none`` changes
nothing, exact resume with it, and the CLI flag.

Runs on the synthetic dataset and the toy configs of tests/helpers (datasets.py, train.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers.datasets import write_synthetic_dataset
from helpers.train import LTE_SMALL, assert_same_weights, train_config, weights

import gi_bench.baselines.train as train_module
from gi_bench.baselines.checkpoint import read_checkpoint
from gi_bench.baselines.train import AUGMENTATIONS, augment_rigid, rigid_motion, train
from gi_bench.cli import main
from gi_bench.dataset.torch_data import SceneBatch, TrainBatches, eval_scenes, open_split
from gi_bench.errors import UsageError

# RenderFormer shrunk to a few thousand parameters: it sees positions (unlike the constant model), so an
# augmentation that reaches it changes the weights, and a step takes milliseconds.
RF_SMALL = dict(width=12, heads=2, encoder_layers=1, decoder_layers=1, ffn_hidden=16, registers=1, normal_freqs=1,
                rope_max_freq=4.0)
MODELS = {"renderformer": dict(model="renderformer", preset="tiny", model_overrides=RF_SMALL, lr=1e-2),
          "lte": dict(model="lte", preset="tiny", model_overrides=LTE_SMALL, lr=1e-3)}


@pytest.fixture
def data(tmp_path):
    return write_synthetic_dataset(tmp_path / "data", n_train=4, n_val=1, scene_points=64, queries=32)


def _unit(x):
    return x / x.norm(dim=1, keepdim=True)


def _scene_batch(seed=0, n=40, m=24) -> SceneBatch:
    """Random points in a 4 m × 3 m × 2.5 m room away from the origin, unit normals, random colours."""
    g = torch.Generator().manual_seed(seed)
    offset = torch.tensor([10.0, -5.0, 0.0])
    size = torch.tensor([4.0, 3.0, 2.5])
    pts = torch.cat([torch.rand(n, 3, generator=g) * size + offset, _unit(torch.randn(n, 3, generator=g)),
                     torch.rand(n, 6, generator=g)], dim=1)
    qs = torch.cat([torch.rand(m, 3, generator=g) * size + offset, _unit(torch.randn(m, 3, generator=g)),
                    torch.rand(m, 3, generator=g)], dim=1)
    return SceneBatch("s", pts, qs, torch.rand(m, 3, generator=g), torch.arange(m))


def test_rigid_motion_is_an_orthogonal_turn_about_z_with_both_handednesses():
    dets, angles = [], set()
    for slot in range(40):
        m = rigid_motion(7, 3, slot)
        assert m.shape == (3, 3)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
        np.testing.assert_array_equal(m[2], [0.0, 0.0, 1.0])  # z is kept: the motion is about the up axis
        np.testing.assert_array_equal(m[:2, 2], [0.0, 0.0])
        dets.append(round(float(np.linalg.det(m)), 9))
        angles.add(round(math.atan2(m[1, 1], m[0, 1]), 6))  # m·e_y = R_z(θ)·e_y does not see the mirror
    assert set(dets) == {1.0, -1.0}  # mirrored about half the time (P(one sign only) = 2^-39)
    assert 10 <= dets.count(-1.0) <= 30
    assert len(angles) == 40  # angles are continuous, not a few fixed ones


def test_rigid_motion_is_a_pure_function_of_seed_step_slot():
    assert np.array_equal(rigid_motion(3, 5, 1), rigid_motion(3, 5, 1))
    others = [rigid_motion(3, 6, 1), rigid_motion(3, 5, 0), rigid_motion(4, 5, 1)]
    assert all(not np.allclose(rigid_motion(3, 5, 1), o) for o in others)
    # differs between steps for the same slot
    assert len({rigid_motion(0, step, 0).round(9).tobytes() for step in range(20)}) == 20


@pytest.mark.parametrize("slot", range(6))
def test_augment_rigid_preserves_geometry_and_keeps_everything_else(slot):
    sb = _scene_batch(slot)
    before = (sb.scene_points.clone(), sb.queries.clone())
    out = augment_rigid(sb, rigid_motion(11, 2, slot))
    assert torch.equal(sb.scene_points, before[0]) and torch.equal(sb.queries, before[1])  # input untouched
    assert out.scene_points.dtype == torch.float32 and out.queries.shape == sb.queries.shape
    assert not torch.allclose(out.scene_points[:, :3], sb.scene_points[:, :3], atol=1e-3)  # it does move
    # albedo / emission / targets / ids unchanged
    assert torch.equal(out.scene_points[:, 6:], sb.scene_points[:, 6:])
    assert torch.equal(out.queries[:, 6:], sb.queries[:, 6:])
    assert torch.equal(out.target, sb.target) and torch.equal(out.query_id, sb.query_id)
    # rigid: all pairwise distances over scene and query points together are kept
    p0 = torch.cat([sb.scene_points[:, :3], sb.queries[:, :3]]).double()
    p1 = torch.cat([out.scene_points[:, :3], out.queries[:, :3]]).double()
    torch.testing.assert_close(torch.cdist(p1, p1), torch.cdist(p0, p0), atol=2e-5, rtol=0)
    # normals stay unit, and n·(p − q) between every scene point and every query is kept (same motion for both)
    torch.testing.assert_close(out.scene_points[:, 3:6].norm(dim=1), torch.ones(len(sb.scene_points)),
                               atol=1e-6, rtol=0)
    torch.testing.assert_close(out.queries[:, 3:6].norm(dim=1), torch.ones(len(sb.queries)), atol=1e-6, rtol=0)

    def n_dot(b):
        n = b.scene_points[:, None, 3:6].double()
        d = b.scene_points[:, None, :3].double() - b.queries[None, :, :3].double()
        return (n * d).sum(-1), (b.queries[:, None, 3:6].double() * -d.transpose(0, 1)).sum(-1)

    for a, b in zip(n_dot(out), n_dot(sb), strict=True):
        torch.testing.assert_close(a, b, atol=2e-5, rtol=0)
    # about the up axis: heights and the z of normals are kept; the xy box centre of the scene points stays put
    assert torch.equal(out.scene_points[:, 2], sb.scene_points[:, 2]) and torch.equal(out.queries[:, 2],
                                                                                      sb.queries[:, 2])
    torch.testing.assert_close(out.scene_points[:, 5], sb.scene_points[:, 5], atol=1e-7, rtol=0)
    assert out.scene_points[:, :2].mean(0).sub(sb.scene_points[:, :2].mean(0)).norm() < 2.5  # not sent far away


def test_augment_rigid_mirror_flips_handedness():
    sb = _scene_batch(1)
    mirror = np.diag([-1.0, 1.0, 1.0])
    out = augment_rigid(sb, mirror)
    a, b, c = (sb.scene_points[i, :3].double() for i in range(3))
    a2, b2, c2 = (out.scene_points[i, :3].double() for i in range(3))
    orientation = torch.dot(torch.linalg.cross(b - a, c - a), sb.scene_points[3, :3].double() - a)
    orientation2 = torch.dot(torch.linalg.cross(b2 - a2, c2 - a2), out.scene_points[3, :3].double() - a2)
    assert float(orientation) * float(orientation2) < 0
    assert torch.equal(out.queries[:, 3], -sb.queries[:, 3])  # x of normals flips
    with pytest.raises(ValueError, match="3x3"):
        augment_rigid(sb, np.eye(2))


def _spy(monkeypatch):
    """Record every SceneBatch `train` hands the model, split into training and evaluation calls."""
    seen = {"train": [], "eval": []}
    forward = train_module._forward

    def spy(net, sb):
        seen["train" if net.training else "eval"].append(SceneBatch(sb.scene_id, sb.scene_points.clone(),
                                                                    sb.queries.clone(), sb.target.clone(),
                                                                    sb.query_id.clone()))
        return forward(net, sb)

    monkeypatch.setattr(train_module, "_forward", spy)
    return seen


def _same(a: SceneBatch, b: SceneBatch) -> bool:
    return (a.scene_id == b.scene_id and torch.equal(a.scene_points, b.scene_points)
            and torch.equal(a.queries, b.queries) and torch.equal(a.target, b.target)
            and torch.equal(a.query_id, b.query_id))


@pytest.mark.parametrize("augment", AUGMENTATIONS)
def test_what_reaches_the_model(data, tmp_path, monkeypatch, augment):
    """none: exactly TrainBatches' batches; rigid: those, moved by rigid_motion(seed, step, slot). Validation
    (and the best-constant baseline) always sees the stored points."""
    seen = _spy(monkeypatch)
    config = train_config(data, tmp_path / "m.pt", augment=augment)
    train(config)
    reference = TrainBatches(data, "train", config.scenes_per_step, config.queries_per_scene, config.seed)
    expected = []
    for step in range(config.steps):
        for slot, sb in zip(reference.slots(step), reference.batch(step), strict=True):
            expected.append(sb if augment == "none" else augment_rigid(sb, rigid_motion(config.seed, step, slot)))
    assert len(seen["train"]) == len(expected) == config.steps * config.scenes_per_step
    assert all(_same(a, b) for a, b in zip(seen["train"], expected, strict=True))
    if augment == "rigid":  # and the motion did change the positions of every scene
        plain = [sb for step in range(config.steps) for sb in reference.batch(step)]
        assert not any(torch.equal(a.queries, b.queries) for a, b in zip(seen["train"], plain, strict=True))
    val = list(eval_scenes(open_split(data, "val"), config.val_queries_per_scene))
    assert len(seen["eval"]) == 3 and all(_same(a, val[0]) for a in seen["eval"])  # baseline + steps 3 and 6


@pytest.mark.parametrize("model", ["renderformer"])  # lte: the same code path, 73 s (test_train.py resumes lte)
def test_resume_with_rigid_augment_is_exact_and_augment_changes_the_weights(data, tmp_path, model):
    extra = MODELS[model]
    straight = tmp_path / "straight" / "model.pt"
    train(train_config(data, straight, augment="rigid", **extra))
    parted = tmp_path / "parted" / "model.pt"
    assert train(train_config(data, parted, augment="rigid", stop_after=3, **extra)).steps_done == 3
    assert train(train_config(data, parted, augment="rigid", resume=True, **extra)).complete
    assert_same_weights(straight, parted)
    record = read_checkpoint(parted)["training"]
    assert record["augment"] == "rigid" and record["train_config"]["augment"] == "rigid"
    assert read_checkpoint(parted)["resume"]["weights_key"]["augment"] == "rigid"
    # the comparison above can fail: without augmentation the same run ends with other weights
    plain = tmp_path / "plain" / "model.pt"
    train(train_config(data, plain, **extra))
    assert read_checkpoint(plain)["training"]["augment"] == "none"
    assert any(not torch.equal(x, y) for x, y in zip(weights(straight).values(), weights(plain).values(), strict=True))


def test_resume_checks_augment_and_reads_old_checkpoints_as_none(data, tmp_path):
    out = tmp_path / "model.pt"
    train(train_config(data, out, stop_after=2))
    with pytest.raises(UsageError, match=r"trained with augment='none' \(now 'rigid'\)"):
        train(train_config(data, out, resume=True, augment="rigid"))
    # a checkpoint written before the field existed has no "augment" in its weights key: it trained without
    payload = torch.load(out, map_location="cpu", weights_only=True)
    del payload["resume"]["weights_key"]["augment"]
    torch.save(payload, out)
    with pytest.raises(UsageError, match="trained with augment='none'"):
        train(train_config(data, out, resume=True, augment="rigid"))
    assert train(train_config(data, out, resume=True)).complete


def test_bad_augment_is_a_usage_error(data, tmp_path):
    with pytest.raises(UsageError, match="augment must be one of none, rigid, got 'flip'"):
        train(train_config(data, tmp_path / "m.pt", augment="flip"))
    assert not (tmp_path / "m.pt").exists()


class _Result:
    def summary_line(self) -> str:
        return "ok"


def test_cli_flag_reaches_the_config(data, tmp_path, monkeypatch, capsys):
    got = []
    monkeypatch.setattr(train_module, "train", lambda config, dist_info=None: got.append(config) or _Result())
    base = ["train", "--data", str(data), "--model", "constant", "--out", str(tmp_path / "m.pt")]
    assert main(base) == 0
    for name in AUGMENTATIONS:
        assert main([*base, "--augment", name]) == 0
    assert [c.augment for c in got] == ["none", *AUGMENTATIONS]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*base, "--augment", "flip"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gi-bench: error: ") and "--augment" in err and "rigid" in err
