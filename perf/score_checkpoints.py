"""Score checkpoints on the val and test splits of a dataset the way `gi-bench train` scores val: per scene a
fixed subset of 16,384 surface queries, the training loss (relative L2 of log1p values) and PSNR of log1p values,
mean over scenes, beside the best constant irradiance fitted to the train split.

Usage: python perf/score_checkpoints.py DATA CKPT [CKPT ...]   (prints JSON; one torch thread)
"""

from __future__ import annotations

import json
import sys


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__.strip().splitlines()[-1])
    import torch

    from gi_bench.baselines.checkpoint import load_checkpoint
    from gi_bench.baselines.train import constant_baseline, evaluate
    from gi_bench.dataset.torch_data import open_split

    torch.set_num_threads(1)
    data, paths = sys.argv[1], sys.argv[2:]
    train = open_split(data, "train")
    out = {}
    for split in ("val", "test"):
        info = open_split(data, split)
        out[split] = {"best constant": constant_baseline(train, info, 16384, "cpu")}
        for path in paths:
            model, _ = load_checkpoint(path)
            out[split][path] = evaluate(model.eval(), info, 16384, "cpu")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
