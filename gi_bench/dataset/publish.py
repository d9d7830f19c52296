"""`publish_dataset`: a copy of a dataset without any ground truth, for hidden test splits.

The copy holds every content file except those that reveal ground truth, byte-identical to
the source. Withheld: ``ground_truth.parquet`` and, of each view, the shaded EXR with its
AOVs (irradiance, stderr, ...), the PNG preview and the path-traced ``_pt.exr`` /
``_pt.png`` (an image of the scene's light transport). Each view's JSON is rewritten
without its ground-truth statistics (estimator noise and samples, PNG exposure, EXR layer
list), keeping the camera, resolution, pixel counts and path-traced settings, and marked
``"withheld": true``; the view's raster rows stay in queries.parquet (they are inputs).
Each scene's ``meta.json`` drops the withheld file records and marks its reference
statistics ``"withheld": true`` (how many queries were dropped and how noisy the references
are stays public: it is part of what a submission is measured against); the manifest says
``"ground_truth": "withheld"`` and lists the new hashes. ``run.json`` (how and where the
source was made) is not copied. Beside the data go a dataset card (``README.md``, with the YAML
header of Hugging Face dataset repositories) and Croissant 1.0 metadata (``croissant.json``),
both made from the published manifest and files (`gi_bench.dataset.card`).

The source is checked in full first (manifest against every file's sha256), the copy is
built in a scratch folder beside the target and renamed into place when complete, so a
killed publish leaves nothing that looks like a dataset.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from gi_bench.dataset.card import write_card
from gi_bench.dataset.layout import (
    GROUND_TRUTH_NAME,
    META_NAME,
    VIEW_GROUND_TRUTH_KINDS,
    DatasetLayout,
    view_file_names,
)
from gi_bench.dataset.manifest import FileRecord, Manifest, SceneMeta
from gi_bench.errors import UsageError
from gi_bench.files import atomic_write_text, check_writable_location, discard, make_temp_dir, sha256_file

# what a public view JSON keeps (everything else is about the withheld ground truth or images)
PUBLIC_VIEW_KEYS: tuple[str, ...] = ("format_version", "view_id", "view_index", "camera", "resolution",
                                     "pixel_convention", "pixel_classes", "counts", "path_traced", "renderer")


def public_view_record(record: dict) -> dict:
    """A view JSON without its ground truth: `PUBLIC_VIEW_KEYS`, files {"json"}, withheld."""
    out = {k: record[k] for k in PUBLIC_VIEW_KEYS if k in record}
    out["files"] = {}
    out["withheld"] = True
    return out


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
            hidden = {GROUND_TRUTH_NAME}
            view_jsons = set()
            for view in meta.views or []:
                names = view_file_names(view["view_id"])
                hidden |= {names[k] for k in VIEW_GROUND_TRUTH_KINDS}
                view_jsons.add(names["json"])
            kept = {}
            for name in sorted(meta.files):
                if name in hidden:
                    withheld += 1
                    continue
                target = tmp_layout.scene_file(sid, name)
                target.parent.mkdir(parents=True, exist_ok=True)
                if name in view_jsons:
                    record = json.loads(src_layout.scene_file(sid, name).read_text(encoding="utf-8"))
                    target.write_text(json.dumps(public_view_record(record), indent=2) + "\n", encoding="utf-8")
                    kept[name] = FileRecord(sha256=sha256_file(target), bytes=target.stat().st_size)
                else:
                    shutil.copyfile(src_layout.scene_file(sid, name), target)
                    kept[name] = meta.files[name]
                files[DatasetLayout.relative_scene_file(sid, name)] = kept[name].sha256
            public = dataclasses.replace(
                meta,
                files=kept,
                views=None if meta.views is None else [
                    {**v, "files": [view_file_names(v["view_id"])["json"]]} for v in meta.views],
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
        write_card(tmp)  # README.md (Hugging Face dataset card) and croissant.json, from the manifest just written
        if out.exists():
            out.rmdir()  # empty, checked above
        tmp.rename(out)
    except BaseException:
        discard(tmp)
        raise
    return PublishReport(out=out, scenes=len(manifest.scene_ids()), withheld_files=withheld, state=state)
