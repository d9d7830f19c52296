"""Named dataset presets: what a scene looks like and how many points it gets.

A preset is an explicit entry in `PRESETS` (no import-time registration). Every value that
shapes a scene lives here, so the full config can be written into each scene's provenance
and a scene is a pure function of (preset, dataset seed, scene index).

Splits: each preset gives disjoint, half-open scene-index ranges per split. Scene `i`'s
content depends only on (preset, seed, i), so the first validation scene is the same scene
whether a dataset has 10 or 10,000 scenes.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from typing import Any

SPLITS: tuple[str, ...] = ("train", "val", "test")

# Global index ranges shared by all presets (disjoint by construction).
DEFAULT_SPLIT_RANGES: dict[str, tuple[int, int]] = {
    "train": (0, 1_000_000),
    "val": (1_000_000, 1_100_000),
    "test": (1_100_000, 1_200_000),
}


@dataclass(frozen=True)
class SplitSettings:
    """What the scenes of one split get references for, and how precisely (`Preset.settings`)."""

    target_rel_error: float  # adaptive sampling stops at this relative standard error of a query (luminance)
    min_spp: int
    max_spp: int
    query_points: int  # surface queries sampled per scene (those passing the probe check keep references)
    views: int  # cameras per scene (0: none)
    view_width: int
    view_height: int
    view_pt_spp: int  # samples per pixel of each view's path-traced image (0: none)

    def problems(self) -> list[str]:
        """What is wrong with these settings, each naming the field (empty when they are usable)."""
        out = []
        t = self.target_rel_error
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t < 1:
            out.append(f"target_rel_error must be a number in (0, 1), got {t!r}")
        ints = {"min_spp": 2, "max_spp": 2, "query_points": 1, "views": 0, "view_width": 1, "view_height": 1,
                "view_pt_spp": 0}
        for name, low in ints.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                out.append(f"{name} must be an integer >= {low}, got {v!r}")
        if not out and self.max_spp < self.min_spp:
            out.append(f"max_spp ({self.max_spp}) must be >= min_spp ({self.min_spp})")
        return out


SPLIT_SETTING_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(SplitSettings))

# Training references: a regression on unbiased targets averages their noise out over many
# queries and scenes (the published method used 1,024 rays per point), so train scenes get a
# 12 % target capped at 256 samples and no views; val/test keep the preset's precise target
# (docs/scenes.md, "Reference budgets per split").
TRAIN_REFERENCES: dict[str, Any] = {"target_rel_error": 0.12, "min_spp": 32, "max_spp": 256, "views": 0}


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    num_scenes: int
    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)
    split_ranges: dict[str, tuple[int, int]] = field(default_factory=lambda: dict(DEFAULT_SPLIT_RANGES))
    # fixed scene counts per split (a versioned benchmark): the full dataset holds exactly these,
    # a smaller one keeps their proportions (`split_counts`); None: `split_fractions` decide
    split_sizes: dict[str, int] | None = None
    # floorplan
    min_rooms: int = 1
    max_rooms: int = 3
    l_shape_prob: float = 0.3
    grid: float = 0.5  # metres; room walls snap to it
    min_room_width: float = 2.5  # interior, metres
    max_aspect: float = 2.5
    room_area_range: tuple[float, float] = (9.0, 30.0)  # m² per room, drives outline size
    ceiling_height_range: tuple[float, float] = (2.4, 3.2)
    wall_thickness_range: tuple[float, float] = (0.15, 0.3)
    extra_door_prob: float = 0.3
    window_prob: float = 0.5  # per exterior wall of a room
    exterior_emitter: bool = False  # a sky/sun outside the windows; else dark exterior
    # furniture
    furniture_per_m2: float = 0.25
    max_furniture_per_room: int = 12
    # materials
    glossy: bool = False
    pattern_prob: float = 0.3  # probability that a surface gets a spatially varying albedo
    # lights
    lights_per_m2: float = 1 / 12
    lights_off_prob: float = 0.2  # per room; never all rooms of a scene
    lamp_prob: float = 0.5
    strip_prob: float = 0.2
    cct_range: tuple[float, float] = (2700.0, 6500.0)
    # geometric detail: tessellation cells per metre (0 = minimal)
    detail: float = 0.0
    # point sets
    scene_points: int = 20_000
    query_points: int = 2_097_152
    # references (Mitsuba): adaptive sampling until the relative standard error of each query
    # point's irradiance (luminance) is at most the target, or the sample cap is reached
    reference_target_rel_error: float = 0.02
    reference_min_spp: int = 32
    reference_max_spp: int = 4096
    # views (part of the references: --no-references skips them): cameras per scene, the
    # raster's resolution (one query point per pixel, references at the settings above) and
    # the samples per pixel of the conventional path-traced (mi.render) image of each view
    views: int = 4
    view_width: int = 512
    view_height: int = 512
    view_pt_spp: int = 64
    # per split, overrides of the reference and view settings above ({split: {SplitSettings field: value}});
    # a split without an entry gets the settings above
    split_settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.split_sizes is not None:
            if set(self.split_sizes) != set(SPLITS) or sum(self.split_sizes.values()) != self.num_scenes:
                raise ValueError(f"preset {self.name!r}: split_sizes must give every split and sum to num_scenes")
        for split, overrides in self.split_settings.items():
            if split not in SPLITS:
                raise ValueError(f"preset {self.name!r}: split_settings names unknown split {split!r}")
            unknown = sorted(set(overrides) - set(SPLIT_SETTING_FIELDS))
            if unknown:
                raise ValueError(f"preset {self.name!r}: split_settings[{split!r}] has unknown keys {unknown}")

    def settings(self, split: str) -> SplitSettings:
        """The reference and view settings of `split`: the preset's, with that split's overrides."""
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
        base = SplitSettings(
            target_rel_error=self.reference_target_rel_error, min_spp=self.reference_min_spp,
            max_spp=self.reference_max_spp, query_points=self.query_points, views=self.views,
            view_width=self.view_width, view_height=self.view_height, view_pt_spp=self.view_pt_spp)
        return dataclasses.replace(base, **self.split_settings.get(split, {}))

    def with_split_settings(self, overrides: dict[str, dict[str, Any]]) -> Preset:
        """This preset with `overrides` ({split: {field: value}}) laid over its own split settings;
        ValueError naming an unknown split or field, or a value no split can use."""
        merged = {split: dict(values) for split, values in self.split_settings.items()}
        for split, values in overrides.items():
            merged.setdefault(split, {}).update(values)
        out = dataclasses.replace(self, split_settings=merged)
        for split in SPLITS:
            problems = out.settings(split).problems()
            if problems:
                raise ValueError(f"{split} split: {'; '.join(problems)}")
        return out

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def split_counts(self, num_scenes: int) -> dict[str, int]:
        """How many scenes of each split a dataset of `num_scenes` holds.

        Every split gets at least one scene when num_scenes >= 3; the rest follows the
        preset's fractions, with rounding remainders going to train.
        """
        if num_scenes < 0:
            raise ValueError("num_scenes must be >= 0")
        counts = {s: 0 for s in SPLITS}
        if num_scenes == 0:
            return counts
        if num_scenes < 3:
            counts["train"] = num_scenes
            return counts
        if self.split_sizes is not None:
            # exact integer proportions of the fixed sizes (the full count gives them exactly)
            total = sum(self.split_sizes.values())
            for s in ("val", "test"):
                counts[s] = max(1, num_scenes * self.split_sizes[s] // total)
            counts["train"] = num_scenes - counts["val"] - counts["test"]
            return counts
        fr = dict(zip(SPLITS, self.split_fractions, strict=True))
        for s in ("val", "test"):
            counts[s] = max(1, int(num_scenes * fr[s]))
        counts["train"] = num_scenes - counts["val"] - counts["test"]
        return counts

    def split_size(self, split: str) -> int:
        """How many scenes `split` has in the preset's full dataset."""
        return self.split_counts(self.num_scenes)[split]

    def split_scene_indices(self, split: str, count: int | None = None) -> list[tuple[str, int]]:
        """(split, global index) of the first `count` scenes of one split (default: all the preset's
        full dataset holds): the same scenes a full run makes. ValueError past the split's size when
        the preset fixes its sizes, or past the split's index range."""
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
        size = self.split_size(split)
        count = size if count is None else int(count)
        if self.split_sizes is not None and count > size:
            raise ValueError(f"preset {self.name!r} fixes its {split} split at {size} scenes, asked for {count}")
        start, stop = self.split_ranges[split]
        if count > stop - start:
            raise ValueError(f"preset {self.name!r} holds at most {stop - start} {split} scenes")
        return [(split, start + k) for k in range(count)]

    def scene_indices(self, num_scenes: int) -> list[tuple[str, int]]:
        """(split, global scene index) pairs: the first scenes of each split's range."""
        out: list[tuple[str, int]] = []
        for split, count in self.split_counts(num_scenes).items():
            start, stop = self.split_ranges[split]
            if count > stop - start:
                raise ValueError(f"preset {self.name!r} holds at most {stop - start} {split} scenes")
            out.extend((split, start + k) for k in range(count))
        return out


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in [
        Preset(
            name="tiny",
            description="CI and demos: a handful of small one- or two-room scenes in seconds.",
            num_scenes=4,
            split_fractions=(0.5, 0.25, 0.25),
            max_rooms=2,
            room_area_range=(8.0, 16.0),
            furniture_per_m2=0.2,
            max_furniture_per_room=5,
            scene_points=2_048,
            query_points=8_192,
            # CI-sized references: 10 % target noise, at most 256 samples per point
            reference_target_rel_error=0.10,
            reference_min_spp=16,
            reference_max_spp=256,
            views=1,
            view_width=64,
            view_height=48,
            view_pt_spp=16,
        ),
        Preset(
            name="small",
            description="CPU training sets: a few hundred modest scenes with fewer points.",
            num_scenes=300,
            max_rooms=3,
            scene_points=8_192,
            query_points=65_536,
            reference_target_rel_error=0.03,
            reference_max_spp=2048,
            views=2,
            view_width=128,
            view_height=128,
            view_pt_spp=64,
            # val/test: 16,384 surface queries per scene are plenty to score (a scene's mean
            # metric over them moves far less than between scenes) at the precise 3 % target
            split_settings={"train": dict(TRAIN_REFERENCES), "val": {"query_points": 16_384},
                            "test": {"query_points": 16_384}},
        ),
        Preset(
            name="v1",
            description=(
                "The gi-bench v1 benchmark: 2,000 train, 32 val and 64 test scenes of 1-3 rooms with "
                "every kind of light (panels, lamps, strips, daylight through windows), 20,000 scene "
                "points each; its test split is what the leaderboard scores."
            ),
            num_scenes=2_096,
            split_sizes={"train": 2_000, "val": 32, "test": 64},
            min_rooms=1,
            max_rooms=3,
            exterior_emitter=True,
            scene_points=20_000,
            query_points=16_384,
            reference_target_rel_error=0.05,
            reference_min_spp=32,
            reference_max_spp=1024,
            views=2,
            view_width=128,
            view_height=96,
            view_pt_spp=64,
            # sized so that each split regenerates on a 2-core machine in about an hour: train scenes
            # get 8,192 surface queries (the published method's per-scene batch) at the train target,
            # capped at 128 samples; val/test the 5 % target on 16,384 surface queries and 2 views
            split_settings={"train": dict(TRAIN_REFERENCES, query_points=8_192, min_spp=16, max_spp=128)},
        ),
        Preset(
            name="paper",
            description=(
                "The published method's scale: about 14,000 indoor scenes with 20,000 scene "
                "points and 2,097,152 (256·256·32) query points each."
            ),
            num_scenes=14_000,
            split_fractions=(0.985, 0.0075, 0.0075),
            max_rooms=2,
            scene_points=20_000,
            query_points=2_097_152,
            # val/test: 131,072 surface queries + the 4 views at the precise 2 % target
            split_settings={"train": dict(TRAIN_REFERENCES), "val": {"query_points": 131_072},
                            "test": {"query_points": 131_072}},
        ),
        Preset(
            name="mega",
            description=(
                "Scaling studies: large multi-room apartments tessellated to at least "
                "1,000,000 triangles per scene."
            ),
            num_scenes=12,
            min_rooms=4,
            max_rooms=6,
            room_area_range=(12.0, 30.0),
            furniture_per_m2=0.3,
            detail=30.0,
            glossy=True,
            scene_points=20_000,
            query_points=2_097_152,
            split_settings={"train": dict(TRAIN_REFERENCES), "val": {"query_points": 131_072},
                            "test": {"query_points": 131_072}},
        ),
    ]
}


class UnknownPresetError(ValueError):
    pass


def get_preset(name: str) -> Preset:
    """Look a preset up by name, with a "did you mean" hint for typos."""
    try:
        return PRESETS[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(PRESETS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UnknownPresetError(
            f"unknown preset {name!r}{hint}; choose one of: {', '.join(PRESETS)}"
        ) from None
