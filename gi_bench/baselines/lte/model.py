"""`LightTransportEmbedding` ("lte"): the light transport 3D embedding model, in plain PyTorch.

    forward(scene_points [N, 12], query_points [M, 9]) -> irradiance [M, 3]  (W·m⁻², >= 0)
    encode(scene_points) -> EncodedScene      (anchors + features; reusable for any queries)
    decode(encoded, query_points) -> [M, 3]
    encode_batch([scene_points, ...]) -> [EncodedScene, ...]   (one packed PTv3 pass)

Pipeline (sizes of the ``paper`` preset, see `config`): scene points -> normalized 12-channel
features -> grouping stages (20k -> 10k -> 5k anchors, widths 64, 128) -> PTv3 U-Net on the
anchors (-> 128 channels per anchor) -> local query decoder (k=32 anchors per query, 6 blocks).

Input decisions (the same at training and inference, nothing is stored with the model):

- Positions: each scene is centred on its bounding-box centre and divided by half its longest
  side, so it spans [-1, 1] along that side; queries use the same transform. Scale removal is
  physically sound: irradiance from a fixed emitted radiance depends on solid angles, which a
  uniform scaling of the scene leaves unchanged. A scene whose points all coincide keeps scale 1.
- Emission is HDR (up to ~1e3 W·sr⁻¹·m⁻²): it enters as log1p(emission), so a 1000x brighter
  light is a shift of ~7, not a value that swamps every LayerNorm. Negative values (unphysical)
  are clamped to 0 first. Normals and albedo enter as given.
- The output is irradiance itself (Softplus head); training compares log1p of it with log1p of
  the target (`gi_bench.baselines.losses.relative_l2_log_loss`).

Determinism: the grouping samplers are deterministic (FPS starts at the point farthest from the
centroid; voxel-grid sampling keeps the point nearest each voxel's centre), and in eval mode the
serialization orders are never shuffled and dropout / drop path are off, so eval outputs repeat
exactly. A permutation of the scene points changes the output only through ties (equal distances,
points sharing a serialization code and their order inside a patch) and float summation order.
Measured on a 600-1,500-point box room (tests/baselines/lte/test_model.py) with either sampler: a max
difference of 0.0; the test's tolerance is 1e-4 of the largest output.

Dtype and device: float64 (or other float) inputs are accepted and cast to the model's dtype, so the
output is always in the model's dtype (float32 unless the model was converted). Inputs must be on the
model's device (else `ModelInputError`); the output is on that device.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from gi_bench.baselines.common import ModelInputError, check_inputs, check_query_points, check_scene_points
from gi_bench.baselines.lte.config import LTEConfig
from gi_bench.baselines.lte.decoder import LocalQueryDecoder
from gi_bench.baselines.lte.grouping import GroupingStage
from gi_bench.baselines.lte.ptv3 import PointTransformerV3

MODEL_NAME = "lte"


@dataclass
class EncodedScene:
    """One scene after the encoder: what the decoder needs for any number of queries."""

    anchors: torch.Tensor  # [A, 3] anchor positions, normalized scene units
    features: torch.Tensor  # [A, C] anchor features
    center: torch.Tensor  # [3] metres: the normalization's centre
    scale: torch.Tensor  # [] metres per normalized unit

    def normalize(self, positions: torch.Tensor) -> torch.Tensor:
        """[.., 3] metres -> normalized scene units."""
        return (positions - self.center) / self.scale


def scene_normalization(positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """[N, 3] metres -> (centre [3], scale []) mapping the bounding box into [-1, 1] along its longest side."""
    low, high = positions.min(0).values, positions.max(0).values
    scale = (high - low).max() / 2
    scale = torch.where(scale > 0, scale, torch.ones_like(scale))
    return (low + high) / 2, scale


class LightTransportEmbedding(nn.Module):
    """Scene points -> anchors with light transport features -> irradiance at any query point."""

    def __init__(self, config: LTEConfig | None = None) -> None:
        super().__init__()
        config = LTEConfig() if config is None else config
        if not isinstance(config, LTEConfig):
            raise TypeError(f"config must be an LTEConfig, got {type(config).__name__}")
        config.check()
        self.config = config
        channels = 12
        stages = []
        for ratio, k, width in zip(config.grouping_ratios, config.grouping_k, config.grouping_channels, strict=True):
            stages.append(GroupingStage(channels, width, ratio, k, config.sampler, config.fps_max_points,
                                        config.knn_chunk))
            channels = width
        self.grouping = nn.ModuleList(stages)
        self.encoder = PointTransformerV3(config, channels)
        self.decoder = LocalQueryDecoder(config, self.encoder.out_channels)

    def _dtype(self) -> torch.dtype:
        return next(self.parameters()).dtype

    def _check_device(self, name: str, x) -> None:
        device = next(self.parameters()).device
        if isinstance(x, torch.Tensor) and x.device != device:
            raise ModelInputError(f"{name} is on {x.device} but the model is on {device}; move the inputs (or the "
                                  f"model, with model.to(...)) to one device")

    def _group(self, scene_points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        self._check_device("scene_points", scene_points)
        check_scene_points(scene_points)
        points = scene_points.to(self._dtype())
        center, scale = scene_normalization(points[:, :3])
        xyz = (points[:, :3] - center) / scale
        feat = torch.cat([xyz, points[:, 3:9], torch.log1p(points[:, 9:12].clamp(min=0))], dim=1)  # [N, 12]
        for stage in self.grouping:
            xyz, feat = stage(xyz, feat)
        return xyz, feat, center, scale

    def encode_batch(self, scenes: list[torch.Tensor]) -> list[EncodedScene]:
        """Encode several scenes with one packed PTv3 pass (clouds never mix); one `EncodedScene` each."""
        if not scenes:
            return []
        grouped = [self._group(s) for s in scenes]
        coord = torch.cat([g[0] for g in grouped])
        feat = torch.cat([g[1] for g in grouped])
        counts = torch.tensor([g[0].shape[0] for g in grouped], device=coord.device)
        out = self.encoder(coord, feat, torch.cumsum(counts, 0))
        pieces = torch.split(out, counts.tolist())
        return [EncodedScene(anchors=g[0], features=f, center=g[2], scale=g[3]) for g, f in zip(grouped, pieces,
                                                                                                 strict=True)]

    def encode(self, scene_points: torch.Tensor) -> EncodedScene:
        """[N, 12] scene points -> `EncodedScene` (anchors [A, 3], features [A, C]); equal to
        ``encode_batch([scene_points])[0]``, by the one-cloud path of the U-Net, whose only data-dependent steps are
        the operators of `gi_bench.baselines.lte.ops` (so a single-scene program can be traced or exported)."""
        xyz, feat, center, scale = self._group(scene_points)
        return EncodedScene(anchors=xyz, features=self.encoder(xyz, feat), center=center, scale=scale)

    def decode(self, encoded: EncodedScene, query_points: torch.Tensor) -> torch.Tensor:
        """`EncodedScene`, [M, 9] query points -> [M, 3] irradiance (W·m⁻², >= 0)."""
        self._check_device("query_points", query_points)
        check_query_points(query_points)
        # The anchors' dtype, not the features': under torch.autocast the features are bf16/fp16, and query
        # positions cast to them lose all but 8 (11) bits, which moves queries by cm and changes their neighbours.
        query = query_points.to(device=encoded.anchors.device, dtype=encoded.anchors.dtype)
        query = torch.cat([encoded.normalize(query[:, :3]), query[:, 3:9]], dim=1)
        return self.decoder(encoded.anchors, encoded.features, query)

    def forward(self, scene_points: torch.Tensor, query_points: torch.Tensor) -> torch.Tensor:
        """[N, 12] scene points, [M, 9] query points -> [M, 3] irradiance; the same as decode(encode(...))."""
        self._check_device("scene_points", scene_points)
        self._check_device("query_points", query_points)
        check_inputs(scene_points, query_points)
        return self.decode(self.encode(scene_points), query_points)
