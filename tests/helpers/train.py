"""The toy training set-ups of the training tests, and comparing the weights of two checkpoints."""

from __future__ import annotations

import torch

from gi_bench.baselines.checkpoint import read_checkpoint
from gi_bench.baselines.train import TrainConfig

# LTE "tiny", shrunk further so that a step takes well under a second on 2 CPU cores
LTE_SMALL = dict(grouping_k=[8, 8], grouping_channels=[16, 16], enc_channels=[16, 16, 16], enc_heads=[1, 1, 1],
                 dec_channels=[16, 16], dec_heads=[1, 1], patch_size=32, decoder_k=8, decoder_channels=16)


def train_config(data, out, **kw) -> TrainConfig:
    """A few quick steps of the constant model on `data`, writing `out`; `kw` override any field."""
    base = dict(data=str(data), model="constant", out=str(out), steps=6, lr=0.05, scenes_per_step=2,
                queries_per_scene=16, val_every=3, val_queries_per_scene=32, checkpoint_every=2, log_every=1,
                seed=3, progress=False, command="test")
    base.update(kw)
    return TrainConfig(**base)


def weights(path):
    """The state_dict stored in the checkpoint at `path`."""
    return read_checkpoint(path)["state_dict"]


def assert_same_weights(a, b):
    """The checkpoints at `a` and `b` hold the same tensors under the same names, bit for bit."""
    sa, sb = weights(a), weights(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
