"""`RenderFormerBaseline`: a RenderFormer-style transformer that predicts irradiance at query points, with full
global self-attention over one token per scene primitive (cost quadratic in the number of primitives by
construction). It is the quadratic baseline the point embedding of the light transport paper is compared against.

Inputs (one scene; see `gi_bench.baselines.common`):

    scene_points [N, 12]  x y z nx ny nz albedo_rgb emission_rgb     one token each
    triangles    [T, 15]  optional: v0xyz v1xyz v2xyz albedo_rgb emission_rgb, one token each. The face normal is
                          the right-hand-rule normal of (v1 - v0) × (v2 - v0), so counter-clockwise seen from the lit
                          side; zero-area faces are refused. The standard model signature uses points only.
    query_points [M, 9]   x y z nx ny nz albedo_rgb
    returns      [M, 3]   irradiance, W·m⁻², >= 0, in the model's dtype (inputs are cast to it)

Triangles are passed by keyword, `model(scene_points, query_points, triangles=tris)` or
`model.encode(scene_points, triangles=tris)`; an empty [0, 15] tensor is the same as None. The exported standard
signature (`gi_bench.baselines.export`) takes points only. Tokens are permutation invariant: no token carries an index,
so reordering scene points (or triangles) changes the output only by float summation order (tests: 1e-5 relative).
Bad input raises `ModelInputError` (shape, dtype, NaN/inf, empty scene, zero-area triangle, device mismatch); a scene
of N = 1 point (or N coincident points) is valid: its half-extent is clamped to `MIN_SCENE_HALF_EXTENT`.

Model, top to bottom:

- Positions are normalised per scene: p' = (p - c) / s with c the centre of the axis-aligned box of all primitive
  positions (points and triangle vertices) and s half its longest side (at least 1 mm), so every scene lies in
  [-1, 1]³ and the model is invariant to where a scene sits and how large it is. Query positions use the same c, s.
- Position enters only through a 3D rotary encoding (RoPE) of q and k in every attention layer: each head's channels
  are split into 3 groups of `head_dim // 6` channel pairs, rotated by x', y' and z' at log-spaced frequencies
  (`rope_min_freq` .. `rope_max_freq`); leftover channels are not rotated. A triangle's position is its centroid;
  its shape enters as an embedding of its vertex offsets from the centroid. Registers are not rotated.
- Token = learned type token + RMSNorm(Linear(albedo, log10(1 + emission))) + RMSNorm(Linear(NeRF(normal))).
- Encoder: `encoder_layers` pre-RMSNorm blocks of global self-attention (QK-norm, RoPE) and SwiGLU over all tokens.
- Decoder: each query token (learned token + albedo and NeRF(normal) embeddings) passes `decoder_layers`
  pre-RMSNorm blocks of cross-attention to all scene tokens (RoPE on the query position too) and SwiGLU. Queries
  never attend to each other, so a query's prediction does not depend on which other queries are decoded with it;
  they are decoded `query_chunk` at a time.
- Head: RMSNorm, Linear -> 3, u = Softplus(.) >= 0 read as log10(1 + E) (RenderFormer predicts log10(1 + HDR)), and
  E = 10^u - 1 = expm1(u · ln 10) >= 0. u is clamped at 30 (E = 1e30 W·m⁻²) so float32 never overflows to inf.

`encode` holds everything that depends only on the scene (including each decoder layer's rotated keys and values)
and `decode` everything per query, so an evaluation can time the two apart and reuse an encoding across views.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from gi_bench.baselines.common import QUERY_CHANNELS, SCENE_CHANNELS, ModelInputError, check_inputs
from gi_bench.baselines.renderformer.config import RenderFormerConfig

MODEL_NAME = "renderformer"
TRIANGLE_CHANNELS = 15
MAX_LOG10_IRRADIANCE = 30.0
MIN_SCENE_HALF_EXTENT = 1e-3  # metres; keeps a one-point scene from dividing by zero


def _checking() -> bool:
    """False while torch.export or TorchScript trace the model: the input checks are data-dependent and cannot be
    traced (`gi_bench.baselines.export.load_model_file` runs them before calling an exported program)."""
    return not (torch.jit.is_tracing() or torch.compiler.is_compiling())


# -- encodings ------------------------------------------------------------------------------------------------------

def nerf_encoding(x: torch.Tensor, n_freqs: int) -> torch.Tensor:
    """[..., c] -> [..., c · (1 + 2·n_freqs)]: x, then sin and cos of 2^k·π·x for k < n_freqs."""
    if n_freqs == 0:
        return x
    scales = math.pi * 2.0 ** torch.arange(n_freqs, device=x.device, dtype=x.dtype)  # [F]
    angles = (x[..., None] * scales).flatten(-2)  # [..., c·F]
    return torch.cat([x, angles.sin(), angles.cos()], dim=-1)


class Rotary3D(nn.Module):
    """3D rotary position encoding of one head's channels.

    Channel pair i couples channels i and i + head_dim/2. Pairs [a·P, (a+1)·P) rotate by angle pos[a]·freq[i mod P]
    for axis a in (x, y, z), P = head_dim // 6; the remaining pairs do not rotate. Rotating q at p and k at p' by
    such block rotations makes q·k depend on p - p' only.
    """

    def __init__(self, head_dim: int, min_freq: float, max_freq: float):
        super().__init__()
        self.head_dim = head_dim
        self.pairs_per_axis = head_dim // 6
        freqs = torch.logspace(math.log10(min_freq), math.log10(max_freq), self.pairs_per_axis)
        # Not a parameter and not saved: it is a pure function of the config.
        self.register_buffer("freqs", freqs, persistent=False)

    def cos_sin(self, pos: torch.Tensor | None, n: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Positions [L, 3] -> (cos, sin), each [L, head_dim]. pos=None gives the identity rotation for n tokens."""
        half = self.head_dim // 2
        if pos is None:
            ones = torch.ones(n, self.head_dim, device=self.freqs.device, dtype=self.freqs.dtype)
            return ones, torch.zeros_like(ones)
        angles = (pos[:, :, None] * self.freqs.to(pos.dtype)).flatten(1)  # [L, 3P]
        angles = F.pad(angles, (0, half - angles.shape[1]))  # [L, head_dim/2]; unrotated pairs get angle 0
        angles = torch.cat([angles, angles], dim=1)  # [L, head_dim]
        return angles.cos(), angles.sin()


def apply_rotary(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Rotate x [..., L, head_dim] by the per-token angles in cos/sin [L, head_dim]."""
    x1, x2 = x.chunk(2, dim=-1)
    return x * cos + torch.cat([-x2, x1], dim=-1) * sin


# -- attention ------------------------------------------------------------------------------------------------------

def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, kernel: str) -> torch.Tensor:
    """softmax(q·kᵀ/√d)·v for q [H, Lq, d], k, v [H, Lk, d] -> [H, Lq, d].

    `math` writes the score matrix [H, Lq, Lk] out explicitly (memory quadratic in tokens); `efficient` hands the
    same computation to torch's SDPA, which may choose a flash or memory-efficient kernel that never stores it.
    """
    if kernel == "math":
        scores = (q @ k.transpose(-2, -1)) * (q.shape[-1] ** -0.5)
        return scores.softmax(dim=-1) @ v
    return F.scaled_dot_product_attention(q[None], k[None], v[None])[0]


class SwiGLU(nn.Module):
    def __init__(self, width: int, hidden: int):
        super().__init__()
        self.gate = nn.Linear(width, hidden, bias=False)
        self.up = nn.Linear(width, hidden, bias=False)
        self.down = nn.Linear(hidden, width, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.down(F.silu(self.gate(x)) * self.up(x))


class _HeadNorm(nn.Module):
    """QK-norm: RMSNorm over each head's channels, or the identity when switched off."""

    def __init__(self, head_dim: int, enabled: bool):
        super().__init__()
        self.norm = nn.RMSNorm(head_dim, eps=1e-6) if enabled else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x)


class SelfAttentionBlock(nn.Module):
    """Pre-RMSNorm global self-attention (QK-norm, RoPE) + pre-RMSNorm SwiGLU, both residual. [L, C] -> [L, C]."""

    def __init__(self, config: RenderFormerConfig):
        super().__init__()
        c, self.heads, self.kernel = config.width, config.heads, config.attention
        self.norm1 = nn.RMSNorm(c, eps=1e-6)
        self.qkv = nn.Linear(c, 3 * c, bias=False)
        self.q_norm = _HeadNorm(config.head_dim, config.qk_norm)
        self.k_norm = _HeadNorm(config.head_dim, config.qk_norm)
        self.out = nn.Linear(c, c, bias=False)
        self.norm2 = nn.RMSNorm(c, eps=1e-6)
        self.ffn = SwiGLU(c, config.ffn_hidden)

    def rotated_qkv(self, x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor):
        """x [L, C] -> q, k, v [H, L, d] with QK-norm and RoPE applied to q and k."""
        q, k, v = self.qkv(self.norm1(x)).unflatten(-1, (3, self.heads, -1)).permute(1, 2, 0, 3)  # 3 × [H, L, d]
        q = apply_rotary(self.q_norm(q), cos, sin)
        k = apply_rotary(self.k_norm(k), cos, sin)
        return q, k, v

    def forward(self, x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
        q, k, v = self.rotated_qkv(x, cos, sin)
        x = x + self.out(attend(q, k, v, self.kernel).transpose(0, 1).flatten(1))  # [L, C]
        return x + self.ffn(self.norm2(x))


class CrossAttentionBlock(nn.Module):
    """Pre-RMSNorm cross-attention from query tokens to scene tokens (QK-norm, RoPE on both) + SwiGLU.

    The scene side (`scene_kv`) is computed once per scene by `encode`; `forward` only touches query tokens, each
    attending to the scene alone, so queries stay independent of one another.
    """

    def __init__(self, config: RenderFormerConfig):
        super().__init__()
        c, self.heads, self.kernel = config.width, config.heads, config.attention
        self.norm_q = nn.RMSNorm(c, eps=1e-6)
        self.q = nn.Linear(c, c, bias=False)
        self.kv = nn.Linear(c, 2 * c, bias=False)
        self.q_norm = _HeadNorm(config.head_dim, config.qk_norm)
        self.k_norm = _HeadNorm(config.head_dim, config.qk_norm)
        self.out = nn.Linear(c, c, bias=False)
        self.norm2 = nn.RMSNorm(c, eps=1e-6)
        self.ffn = SwiGLU(c, config.ffn_hidden)

    def scene_kv(self, tokens: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor):
        """Scene tokens [L, C] (already normed by the encoder) -> rotated k, v [H, L, d]."""
        k, v = self.kv(tokens).unflatten(-1, (2, self.heads, -1)).permute(1, 2, 0, 3)
        return apply_rotary(self.k_norm(k), cos, sin), v

    def forward(self, x, k, v, cos, sin) -> torch.Tensor:
        """x [M, C] query tokens, cos/sin [M, d] of the query positions, k/v [H, L, d] -> [M, C]."""
        q = self.q(self.norm_q(x)).unflatten(-1, (self.heads, -1)).transpose(0, 1)  # [H, M, d]
        q = apply_rotary(self.q_norm(q), cos, sin)
        x = x + self.out(attend(q, k, v, self.kernel).transpose(0, 1).flatten(1))
        return x + self.ffn(self.norm2(x))


# -- embeddings -----------------------------------------------------------------------------------------------------

class _NormedLinear(nn.Module):
    """Linear then RMSNorm: RenderFormer's embedding of one attribute group."""

    def __init__(self, c_in: int, width: int, bias: bool = False):
        super().__init__()
        self.linear = nn.Linear(c_in, width, bias=bias)
        self.norm = nn.RMSNorm(width, eps=1e-6)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(self.linear(x))


def material_features(albedo: torch.Tensor, emission: torch.Tensor) -> torch.Tensor:
    """[.., 3], [.., 3] -> [.., 6]: albedo and log10(1 + emission), which tames the emitters' dynamic range."""
    return torch.cat([albedo, torch.log10(1.0 + emission.clamp_min(0.0))], dim=-1)


# -- encoding record ------------------------------------------------------------------------------------------------

@dataclass
class RenderFormerEncoding:
    """What `encode` computes once per scene and `decode` reuses for any number of queries."""

    tokens: torch.Tensor  # [L, C] encoder output (final RMSNorm applied), L = N + T + registers
    center: torch.Tensor  # [3] scene box centre c (metres)
    scale: torch.Tensor  # [] scene half-extent s (metres): p' = (p - c) / s
    kv: list[tuple[torch.Tensor, torch.Tensor]]  # per decoder layer: rotated keys and values, each [H, L, d]

    @property
    def n_tokens(self) -> int:
        return self.tokens.shape[0]


# -- model ----------------------------------------------------------------------------------------------------------

class RenderFormerBaseline(nn.Module):
    """forward(scene_points [N, 12], query_points [M, 9], triangles [T, 15] | None = None) -> irradiance [M, 3]."""

    def __init__(self, config: RenderFormerConfig):
        super().__init__()
        if not isinstance(config, RenderFormerConfig):
            raise TypeError(f"config must be a RenderFormerConfig, got {type(config).__name__}")
        config.raise_if_invalid()
        self.config = config
        c = config.width
        normal_dim = 3 * (1 + 2 * config.normal_freqs)

        self.rope = Rotary3D(config.head_dim, config.rope_min_freq, config.rope_max_freq)
        # Scene tokens: points and triangles share the material and normal embeddings (same physical meaning) and
        # differ by a learned type token; triangles add the embedding of their shape.
        self.point_token = nn.Parameter(torch.randn(c) * 0.02)
        self.triangle_token = nn.Parameter(torch.randn(c) * 0.02)
        self.material_embed = _NormedLinear(6, c)
        self.normal_embed = _NormedLinear(normal_dim, c)
        # Vertex offsets are small numbers; a bias keeps RMSNorm from erasing their size.
        self.shape_embed = _NormedLinear(9 * (1 + 2 * config.normal_freqs), c, bias=True)
        self.register_tokens = nn.Parameter(torch.randn(config.registers, c) * 0.02)
        self.encoder = nn.ModuleList(SelfAttentionBlock(config) for _ in range(config.encoder_layers))
        self.encoder_norm = nn.RMSNorm(c, eps=1e-6)

        self.query_token = nn.Parameter(torch.randn(c) * 0.02)
        self.query_albedo_embed = _NormedLinear(3, c)
        self.query_normal_embed = _NormedLinear(normal_dim, c)
        self.decoder = nn.ModuleList(CrossAttentionBlock(config) for _ in range(config.decoder_layers))
        self.head_norm = nn.RMSNorm(c, eps=1e-6)
        self.head = nn.Linear(c, 3)

    @property
    def _dtype(self) -> torch.dtype:
        return self.point_token.dtype

    @property
    def _device(self) -> torch.device:
        return self.point_token.device

    # -- input checks ----------------------------------------------------------------------------------------------

    def _check_scene(self, scene_points, triangles) -> None:
        if not _checking():
            return
        check_inputs(scene_points, torch.empty((0, QUERY_CHANNELS), device=getattr(scene_points, "device", "cpu")))
        if scene_points.device != self._device:
            raise ModelInputError(f"scene_points is on {scene_points.device} but the model on {self._device}; "
                                  "move the inputs (or the model) to one device")
        if triangles is None:
            return
        if not isinstance(triangles, torch.Tensor):
            raise ModelInputError(f"triangles must be a torch.Tensor or None, got {type(triangles).__name__}")
        if triangles.ndim != 2 or triangles.shape[1] != TRIANGLE_CHANNELS:
            raise ModelInputError(f"triangles must have shape [t, {TRIANGLE_CHANNELS}] (v0 v1 v2 xyz, albedo rgb, "
                                  f"emission rgb), got {list(triangles.shape)}")
        if not triangles.is_floating_point():
            raise ModelInputError(f"triangles must be a floating-point tensor, got {triangles.dtype}")
        if triangles.device != scene_points.device:
            raise ModelInputError(f"triangles is on {triangles.device} but scene_points on {scene_points.device}; "
                                  "move both to one device")
        if triangles.numel() and not bool(torch.isfinite(triangles).all()):
            bad = (~torch.isfinite(triangles)).any(dim=1).nonzero()[:, 0]
            raise ModelInputError(f"triangles has non-finite values in {bad.numel()} rows (first at row {int(bad[0])})")
        v = triangles[:, :9].double().unflatten(1, (3, 3))
        area2 = torch.linalg.vector_norm(torch.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0], dim=1), dim=1)
        bad = (area2 <= 0).nonzero()[:, 0]
        if bad.numel():
            raise ModelInputError(f"triangles has {bad.numel()} zero-area faces (first at row {int(bad[0])}); "
                                  "drop them, they have no normal")

    def _check_queries(self, query_points, encoded: RenderFormerEncoding) -> None:
        if not _checking():
            return
        # check_inputs validates a (scene, queries) pair; a one-row zero scene stands in for the encoded one.
        device = query_points.device if isinstance(query_points, torch.Tensor) else "cpu"
        check_inputs(torch.zeros((1, SCENE_CHANNELS), device=device), query_points)
        if query_points.device != encoded.tokens.device:
            raise ModelInputError(f"query_points is on {query_points.device} but the encoding on "
                                  f"{encoded.tokens.device}; move both to one device")

    # -- scene side ------------------------------------------------------------------------------------------------

    def encode(self, scene_points: torch.Tensor, triangles: torch.Tensor | None = None) -> RenderFormerEncoding:
        """Scene points [N, 12] (and optional triangles [T, 15]) -> the scene's reusable encoding."""
        self._check_scene(scene_points, triangles)
        pts = scene_points.to(self._dtype)
        tris = None if triangles is None or triangles.shape[0] == 0 else triangles.to(self._dtype)

        # Per-scene normalisation from the box of every primitive position (triangle vertices included).
        all_pos = pts[:, :3] if tris is None else torch.cat([pts[:, :3], tris[:, :9].reshape(-1, 3)])
        lo, hi = all_pos.amin(dim=0), all_pos.amax(dim=0)
        center = (lo + hi) / 2
        scale = ((hi - lo).amax() / 2).clamp_min(MIN_SCENE_HALF_EXTENT)

        f = self.config.normal_freqs
        tokens = [self.point_token
                  + self.material_embed(material_features(pts[:, 6:9], pts[:, 9:12]))
                  + self.normal_embed(nerf_encoding(pts[:, 3:6], f))]  # [N, C]
        positions = [(pts[:, :3] - center) / scale]  # [N, 3]
        if tris is not None:
            verts = ((tris[:, :9].unflatten(1, (3, 3)) - center) / scale)  # [T, 3, 3] normalised
            centroid = verts.mean(dim=1)  # [T, 3]
            normal = F.normalize(torch.cross(verts[:, 1] - verts[:, 0], verts[:, 2] - verts[:, 0], dim=1), dim=1)
            offsets = (verts - centroid[:, None]).flatten(1)  # [T, 9]
            tokens.append(self.triangle_token
                          + self.material_embed(material_features(tris[:, 9:12], tris[:, 12:15]))
                          + self.normal_embed(nerf_encoding(normal, f))
                          + self.shape_embed(nerf_encoding(offsets, f)))
            positions.append(centroid)
        pos = torch.cat(positions)  # [N + T, 3]
        cos, sin = self.rope.cos_sin(pos)
        if self.config.registers:
            reg_cos, reg_sin = self.rope.cos_sin(None, self.config.registers)
            cos, sin = torch.cat([cos, reg_cos.to(cos.dtype)]), torch.cat([sin, reg_sin.to(sin.dtype)])
        x = torch.cat([*tokens, self.register_tokens])  # [L, C], L = N + T + R

        for block in self.encoder:
            x = block(x, cos, sin)
        x = self.encoder_norm(x)
        kv = [block.scene_kv(x, cos, sin) for block in self.decoder]
        return RenderFormerEncoding(tokens=x, center=center, scale=scale, kv=kv)

    # -- query side ------------------------------------------------------------------------------------------------

    def decode(self, encoded: RenderFormerEncoding, query_points: torch.Tensor) -> torch.Tensor:
        """Query points [M, 9] -> irradiance [M, 3] (W·m⁻², >= 0), `config.query_chunk` queries at a time."""
        self._check_queries(query_points, encoded)
        qp = query_points.to(self._dtype)
        if not _checking():
            # Traced for export: a Python loop over chunks would fix M, so the program decodes all queries at once.
            return self._decode_chunk(encoded, qp)
        step = self.config.query_chunk
        out = [self._decode_chunk(encoded, qp[i:i + step]) for i in range(0, qp.shape[0], step)]
        return torch.cat(out) if out else qp.new_zeros((0, 3))

    def _decode_chunk(self, encoded: RenderFormerEncoding, qp: torch.Tensor) -> torch.Tensor:
        f = self.config.normal_freqs
        x = (self.query_token
             + self.query_albedo_embed(qp[:, 6:9])
             + self.query_normal_embed(nerf_encoding(qp[:, 3:6], f)))  # [m, C]
        cos, sin = self.rope.cos_sin((qp[:, :3] - encoded.center) / encoded.scale)
        for block, (k, v) in zip(self.decoder, encoded.kv, strict=True):
            x = block(x, k, v, cos, sin)
        u = F.softplus(self.head(self.head_norm(x))).clamp_max(MAX_LOG10_IRRADIANCE)  # log10(1 + E)
        return torch.expm1(u * math.log(10.0))

    def forward(self, scene_points: torch.Tensor, query_points: torch.Tensor,
                triangles: torch.Tensor | None = None) -> torch.Tensor:
        """[N, 12], [M, 9] (, [T, 15]) -> irradiance [M, 3]."""
        if _checking():
            check_inputs(scene_points, query_points)
        return self.decode(self.encode(scene_points, triangles), query_points)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
