"""Pure metric functions for gi-bench: query-point errors, view errors, noise floors, aggregation.

- `gi_bench.metrics.query`: relMSE, SMAPE, log-L1, log-RMSE, PSNR of log1p on [M, 3] irradiance;
  registry ``QUERY_METRICS``.
- `gi_bench.metrics.image`: PSNR, SSIM (after one fixed tone mapping), HDR-FLIP, LPIPS (offline
  only) on [H, W, 3] shaded radiance views; registry ``IMAGE_METRICS``.
- `gi_bench.metrics.noise`: the floor each query metric has from the reference's own standard error, and
  relMSE corrected for it (``relmse_corrected``).
- `gi_bench.metrics.aggregate`: per-scene scores, then the mean over scenes.
- `gi_bench.metrics.intervals`: bootstrap confidence intervals of those means over scenes, paired comparisons.

Every metric declares whether higher is better (``MetricSpec.higher_is_better``) and raises
`MetricInputError` (a ``ValueError`` and a gi-bench ``UsageError``) on inputs it cannot score.
"""

from gi_bench.metrics.aggregate import PSNR_CAP_DB, aggregate_queries, aggregate_views, mean_over_scenes
from gi_bench.metrics.image import (
    IMAGE_METRICS,
    get_image_metric,
    hdr_flip,
    lpips_available,
    psnr_tonemapped,
    score_view,
    ssim_tonemapped,
    tonemap,
    tonemap_exposure,
)
from gi_bench.metrics.intervals import bootstrap_ci, paired_difference
from gi_bench.metrics.noise import NoiseFloor, noise_floors, relmse_corrected
from gi_bench.metrics.query import (
    QUERY_METRICS,
    MetricInputError,
    MetricSpec,
    get_query_metric,
    log_l1,
    log_rmse,
    psnr_log1p,
    relmse,
    score_queries,
    smape,
)

__all__ = [
    "IMAGE_METRICS",
    "PSNR_CAP_DB",
    "QUERY_METRICS",
    "MetricInputError",
    "MetricSpec",
    "NoiseFloor",
    "aggregate_queries",
    "aggregate_views",
    "bootstrap_ci",
    "get_image_metric",
    "get_query_metric",
    "hdr_flip",
    "log_l1",
    "log_rmse",
    "lpips_available",
    "mean_over_scenes",
    "noise_floors",
    "paired_difference",
    "psnr_log1p",
    "psnr_tonemapped",
    "relmse",
    "relmse_corrected",
    "score_queries",
    "score_view",
    "smape",
    "ssim_tonemapped",
    "tonemap",
    "tonemap_exposure",
]
