"""`publish_dataset`: a copy of a dataset without any ground truth, for hidden test splits.

The copy holds every content file except ``ground_truth.parquet``, byte-identical to the
source; each scene's ``meta.json`` drops the ground-truth file record and marks its
reference statistics ``"withheld": true`` (how many queries were dropped and how noisy the
references are stays public: it is part of what a submission is measured against); the
manifest says ``"ground_truth": "withheld"`` and lists the new hashes. ``run.json`` (how
and where the source was made) is not copied.

The source is checked in full first (manifest against every file's sha256), the copy is
built in a scratch folder beside the target and renamed into place when complete, so a
killed publish leaves nothing that looks like a dataset.
"""

from __future__ import annotations

import dataclasses
import shutil
from dataclasses import dataclass
from pathlib import Path

from gi_bench.dataset.atomic import atomic_write_text, check_writable_location, discard, make_temp_dir, sha256_file
from gi_bench.dataset.layout import GROUND_TRUTH_NAME, META_NAME, DatasetLayout
from gi_bench.dataset.manifest import Manifest, SceneMeta
from gi_bench.errors import UsageError


@dataclass
class PublishReport:
    out: Path
    scenes: int
    withheld_files: int
    state: str  # the published manifest's ground_truth


def publish_dataset(src: str | Path, out: str | Path) -> PublishReport:
    src_layout, out = DatasetLayout(src), Path(out)
    if not src_layout.manifest_path.is_file():
        raise UsageError(f"{str(src_layout.root)!r} holds no gi-bench dataset (no manifest.json); "
                         "pass a folder written by gi-bench generate")
    manifest = Manifest.load(src_layout.manifest_path)
    problems = manifest.validate(src_layout.root)
    if problems:
        shown = "; ".join(problems[:3]) + (f"; and {len(problems) - 3} more" if len(problems) > 3 else "")
        raise UsageError(f"{str(src_layout.root)!r} is not a complete, intact dataset: {shown}; "
                         "rerun gi-bench generate on it first")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"--out {str(out)!r} already exists and is not an empty folder; choose a new folder")
    if out.resolve() == src_layout.root.resolve():
        raise UsageError("--out is the source dataset itself; choose a new folder")
    problem = check_writable_location(out)
    if problem:
        raise UsageError(problem)

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(out.parent, f"publish-{out.name}")
    withheld = 0
    try:
        tmp_layout = DatasetLayout(tmp)
        files: dict[str, str] = {}
        for sid in manifest.scene_ids():
            (tmp_layout.scene_dir(sid)).mkdir(parents=True)
            meta = SceneMeta.load(src_layout.scene_file(sid, META_NAME))
            for name in sorted(meta.files):
                if name == GROUND_TRUTH_NAME:
                    withheld += 1
                    continue
                shutil.copyfile(src_layout.scene_file(sid, name), tmp_layout.scene_file(sid, name))
                files[DatasetLayout.relative_scene_file(sid, name)] = meta.files[name].sha256
            public = dataclasses.replace(
                meta,
                files={k: v for k, v in meta.files.items() if k != GROUND_TRUTH_NAME},
                references=None if meta.references is None else {**meta.references, "withheld": True},
            )
            (tmp_layout.scene_file(sid, META_NAME)).write_text(public.to_json(), encoding="utf-8")
            files[DatasetLayout.relative_scene_file(sid, META_NAME)] = sha256_file(
                tmp_layout.scene_file(sid, META_NAME))
        state = "withheld" if manifest.ground_truth == "included" else manifest.ground_truth
        published = dataclasses.replace(manifest, files=dict(sorted(files.items())), ground_truth=state)
        leftover = published.validate(tmp)
        if leftover:  # a bug here must never produce a dataset that looks fine
            raise RuntimeError(f"published copy failed its own check: {leftover[:3]}")
        atomic_write_text(tmp_layout.manifest_path, published.to_json())
        if out.exists():
            out.rmdir()  # empty, checked above
        tmp.rename(out)
    except BaseException:
        discard(tmp)
        raise
    return PublishReport(out=out, scenes=len(manifest.scene_ids()), withheld_files=withheld, state=state)
