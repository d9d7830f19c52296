"""Column names of the public Parquet files (the data contract of docs/data-format.md).

Bump `FORMAT_VERSION` on any change to these columns or to the on-disk layout.

History: "1.0" queries without view columns, no views; "1.1" adds the view rasters
(``views/`` files per scene; ``view_id`` int16, ``px`` ``py`` int32 columns in
queries.parquet, -1 for sampled surface queries). Readers accept 1.0 query files.
"""

FORMAT_VERSION = "1.1"
READABLE_FORMAT_VERSIONS: tuple[str, ...] = ("1.0", "1.1")

SCENE_POINT_COLUMNS: tuple[str, ...] = (
    "x", "y", "z", "nx", "ny", "nz",
    "albedo_r", "albedo_g", "albedo_b",
    "emission_r", "emission_g", "emission_b",
)
QUERY_CHANNEL_COLUMNS: tuple[str, ...] = SCENE_POINT_COLUMNS[:9]
QUERY_COLUMNS: tuple[str, ...] = ("query_id",) + QUERY_CHANNEL_COLUMNS
VIEW_QUERY_EXTRA_COLUMNS: tuple[str, ...] = ("view_id", "px", "py")
# queries.parquet as written since format 1.1: view_id int16, px py int32 (-1: a sampled surface query)
QUERY_FILE_COLUMNS: tuple[str, ...] = QUERY_COLUMNS + VIEW_QUERY_EXTRA_COLUMNS
NOT_A_VIEW = -1
GROUND_TRUTH_COLUMNS: tuple[str, ...] = (
    "query_id",
    "irradiance_r", "irradiance_g", "irradiance_b",
    "irradiance_stderr_r", "irradiance_stderr_g", "irradiance_stderr_b",
    "spp",
)
