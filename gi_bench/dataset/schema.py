"""Column names of the public Parquet files (the data contract in DESIGN.md).

Bump `FORMAT_VERSION` on any change to these columns or to the on-disk layout.
"""

FORMAT_VERSION = "1.0"

SCENE_POINT_COLUMNS: tuple[str, ...] = (
    "x", "y", "z", "nx", "ny", "nz",
    "albedo_r", "albedo_g", "albedo_b",
    "emission_r", "emission_g", "emission_b",
)
QUERY_CHANNEL_COLUMNS: tuple[str, ...] = SCENE_POINT_COLUMNS[:9]
QUERY_COLUMNS: tuple[str, ...] = ("query_id",) + QUERY_CHANNEL_COLUMNS
VIEW_QUERY_EXTRA_COLUMNS: tuple[str, ...] = ("view_id", "px", "py")
GROUND_TRUTH_COLUMNS: tuple[str, ...] = (
    "query_id",
    "irradiance_r", "irradiance_g", "irradiance_b",
    "irradiance_stderr_r", "irradiance_stderr_g", "irradiance_stderr_b",
    "spp",
)
