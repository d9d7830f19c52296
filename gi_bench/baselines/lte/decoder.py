"""The local query decoder: irradiance at each query from its k nearest encoded anchors.

    LocalQueryDecoder(config, anchor_channels)(anchor_xyz [A, 3], anchor_feat [A, C_a], query [M, 9]) -> [M, 3]

- Query embedding: MLP(9 -> C) of the (normalized) position, normal and albedo.
- Neighbours: the k nearest anchors of each query by brute-force `knn` (k > A is clamped to A, so a
  scene with fewer anchors than k uses all of them).
- Block (vector / subtraction cross-attention, Point Transformer style, pre-LayerNorm):
  q = Wq·LN(x), k_j = Wk·LN(f_j), v_j = Wv·LN(f_j), pos_j = MLP(p_j − p_query) (hidden width
  `decoder_pos_hidden`); w_j = softmax_j(MLP(k_j − q + pos_j)) per channel (hidden width
  `decoder_weight_hidden`); x += Dropout(Wo·Σ_j w_j ⊙ (v_j + pos_j)); x += Dropout(FFN(LN(x))) with FFN
  width `decoder_ffn_ratio`·C. The two MLPs are Linear-GELU-Linear without normalization (a LayerNorm
  over the [m, k, C] neighbour tensors doubled the decoder's CPU time); the published text does not give
  their inner layers.
- Head: LayerNorm -> Linear(C -> 3) -> Softplus (irradiance >= 0, in W·m⁻²).
- Queries are decoded `config.query_chunk` at a time: each query depends only on its own
  neighbours, so peak memory is O(query_chunk · k · C) whatever M and A are (plus the anchors'
  projected keys and values, O(A · C) per block, computed once per call). On CPU a chunk is further
  cut into blocks of about `CPU_BLOCK_ELEMENTS` neighbour-tensor elements, so the element-wise passes
  run in cache.
- Inference (no autograd) takes a leaner path with the same values: gathers through the embedding
  kernel, in-place updates of the [m, k, ·] tensors, the softmax normalised after the weighted sum.
  perf/RESULTS.md has the throughput.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from gi_bench.baselines.lte.config import LTEConfig
from gi_bench.baselines.lte.sampling import knn

# On CPU the decoder works through each chunk in blocks of rows whose [rows, k, C] neighbour tensors hold about
# this many elements (4 MiB of float32: they stay in a core's L2 cache between the element-wise passes; 1.3x
# faster than 4,096-row blocks at the tiny preset). GPUs take the whole chunk at once.
CPU_BLOCK_ELEMENTS = 1 << 20


def gather_rows(table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """table [A, C], index [...] int64 -> [..., C]: `table[index]` through the embedding kernel (on CPU several
    times faster than advanced indexing; gradients flow to `table` the same way)."""
    return F.embedding(index, table)


class VectorCrossAttentionBlock(nn.Module):
    """One decoder block: vector cross-attention from a query to its anchors, then an FFN.

    pos_j = P2·GELU(P1·(p_j − p_query)); w_j = softmax_j(W2·GELU(W1·(k_j − q + pos_j))) per channel;
    out = Σ_j w_j ⊙ (v_j + pos_j). `forward` evaluates W1·(k_j − q + pos_j) as (W1·k)_j − W1·q + (W1·P2)·h_j,
    which is the same linear map but moves the widest product off the [m, k, C] neighbour tensors (W1·k is
    computed once per anchor); `reference_forward` is the literal formula (tests compare the two).
    """

    def __init__(self, channels: int, ffn_ratio: float, dropout: float, pos_hidden: int, weight_hidden: int) -> None:
        super().__init__()
        c = channels
        self.norm_q = nn.LayerNorm(c)
        self.norm_kv = nn.LayerNorm(c)
        self.to_q = nn.Linear(c, c)
        self.to_k = nn.Linear(c, c)
        self.to_v = nn.Linear(c, c)
        self.pos = nn.Sequential(nn.Linear(3, pos_hidden), nn.GELU(), nn.Linear(pos_hidden, c))
        self.weight = nn.Sequential(nn.Linear(c, weight_hidden), nn.GELU(), nn.Linear(weight_hidden, c))
        self.out = nn.Linear(c, c)
        self.attn_drop = nn.Dropout(dropout)
        self.drop = nn.Dropout(dropout)
        self.norm_ffn = nn.LayerNorm(c)
        hidden = max(1, int(round(c * ffn_ratio)))
        self.ffn = nn.Sequential(nn.Linear(c, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, c))

    def project_anchors(self, anchor_feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """[A, C] -> (W1·k [A, H], v [A, C]) of every anchor (shared by all query chunks)."""
        h = self.norm_kv(anchor_feat)
        return F.linear(self.to_k(h), self.weight[0].weight), self.to_v(h)

    def _finish(self, x, logits, values_plus_pos):
        w = self.attn_drop(torch.softmax(logits, dim=1))  # per channel, over the neighbours
        attended = (w * values_plus_pos).sum(dim=1)  # [m, C]
        x = x + self.drop(self.out(attended))
        return x + self.drop(self.ffn(self.norm_ffn(x)))

    def forward(self, x, keys_w1, values, neighbours, rel):
        # x [m, C]; keys_w1 [A, H]; values [A, C]; neighbours [m, k]; rel [m, k, 3]
        lin1, lin2 = self.pos[2], self.weight[0]
        c = lin1.out_features
        h = self.pos[1](self.pos[0](rel))  # [m, k, P]
        # pos = P2·h + b2 and (W1·P2)·h in one product: [m, k, C + H]
        both = F.linear(h, torch.cat([lin1.weight, lin2.weight @ lin1.weight]),
                        torch.cat([lin1.bias, lin1.bias.new_zeros(lin2.out_features)]))
        pos, pos_w1 = both[..., :c], both[..., c:]
        # W1·(k − q + pos) + b1 = W1·k − (W1·q − W1·b2 − b1) + (W1·P2)·h
        q_w1 = F.linear(self.to_q(self.norm_q(x)), lin2.weight) - (lin2.bias + lin2.weight @ lin1.bias)  # [m, H]
        inplace = not torch.is_grad_enabled()  # in-place updates only where autograd keeps nothing
        a = gather_rows(keys_w1, neighbours)  # [m, k, H]
        a = a.add_(pos_w1).sub_(q_w1[:, None, :]) if inplace else a + pos_w1 - q_w1[:, None, :]
        logits = self.weight[2](self.weight[1](a))  # [m, k, C]
        vp = gather_rows(values, neighbours)  # [m, k, C]
        vp = vp.add_(pos) if inplace else vp + pos
        if self.training and self.attn_drop.p > 0:
            attended = (self.attn_drop(torch.softmax(logits, dim=1)) * vp).sum(dim=1)
        else:
            # softmax over the neighbours per channel, normalised after the sum: Σ_j e_j·vp_j / Σ_j e_j with
            # e = exp(logit − max_j logit) (the same value; no strided softmax pass, no [m, k, C] weights)
            shifted = logits.sub_(logits.amax(dim=1, keepdim=True)) if inplace else \
                logits - logits.amax(dim=1, keepdim=True)
            e = shifted.exp_() if inplace else shifted.exp()
            attended = (vp.mul_(e) if inplace else vp * e).sum(dim=1) / e.sum(dim=1)  # [m, C]; Σ e >= 1
        x = x + self.drop(self.out(attended))
        return x + self.drop(self.ffn(self.norm_ffn(x)))

    def reference_forward(self, x, anchor_feat, neighbours, rel):
        """The block written literally (slower); `anchor_feat` [A, C] before `project_anchors`."""
        h = self.norm_kv(anchor_feat)
        keys, values = self.to_k(h)[neighbours], self.to_v(h)[neighbours]  # [m, k, C]
        q = self.to_q(self.norm_q(x))
        pos = self.pos(rel)
        return self._finish(x, self.weight(keys - q[:, None, :] + pos), values + pos)


class LocalQueryDecoder(nn.Module):
    """Query embedding, `decoder_blocks` vector cross-attention blocks, Softplus head."""

    def __init__(self, config: LTEConfig, anchor_channels: int, query_channels: int = 9) -> None:
        super().__init__()
        c = config.decoder_channels
        self.k, self.query_chunk, self.knn_chunk = config.decoder_k, config.query_chunk, config.knn_chunk
        self.embed = nn.Sequential(nn.Linear(query_channels, c), nn.GELU(), nn.Linear(c, c))
        self.anchor_proj = nn.Identity() if anchor_channels == c else nn.Linear(anchor_channels, c)
        self.blocks = nn.ModuleList(VectorCrossAttentionBlock(c, config.decoder_ffn_ratio, config.decoder_dropout,
                                                              config.decoder_pos_hidden, config.decoder_weight_hidden)
                                    for _ in range(config.decoder_blocks))
        self.head = nn.Sequential(nn.LayerNorm(c), nn.Linear(c, 3), nn.Softplus())

    def forward(self, anchor_xyz: torch.Tensor, anchor_feat: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        if query.shape[0] == 0:
            return query.new_zeros(0, 3)
        anchors = self.anchor_proj(anchor_feat)
        projected = [block.project_anchors(anchors) for block in self.blocks]
        rows = self.query_chunk
        if anchor_xyz.device.type == "cpu" and not torch.compiler.is_compiling() and not torch.jit.is_tracing():
            rows = max(1, min(rows, CPU_BLOCK_ELEMENTS // (min(self.k, anchor_xyz.shape[0]) * anchors.shape[1])))
        out = []
        for start in range(0, query.shape[0], rows):
            chunk = query[start:start + rows]
            with torch.no_grad():
                neighbours = knn(chunk[:, :3], anchor_xyz, self.k, self.knn_chunk)  # [m, min(k, A)]
            rel = gather_rows(anchor_xyz, neighbours) - chunk[:, None, :3]  # [m, k, 3]
            x = self.embed(chunk)
            for block, (keys_w1, values) in zip(self.blocks, projected, strict=True):
                x = block(x, keys_w1, values, neighbours, rel)
            out.append(self.head(x))
        return torch.cat(out)
