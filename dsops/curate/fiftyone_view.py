"""Manifest -> persistent FiftyOne dataset, refreshed in place; predictions and TP/FP/FN join the same dataset.

One FiftyOne sample per manifest sample, matched by the manifest's sample ``key`` ("source:image", unique index), so
building twice updates, adds and removes samples instead of duplicating them. Fields:

    filepath            absolute image path (the manifest's source root + sample.image)
    key, sha256, source, annotation, subset, split, group
    manifest_version    the manifest version this sample was last synced from
    ground_truth        fo.Detections; bounding_box is FiftyOne's relative [x, y, w, h] from the manifest's pixel xyxy;
                        each detection also carries ``cls`` (class index), ``difficult`` and ``truncated``
    tags                manifest tags + ``issue:<finding code>`` for each validation finding on that image
    dsops_record        hash of what dsops wrote (skips unchanged samples on refresh)
    dsops_synced_tags   the tags dsops wrote at the last sync

Tags are merged three ways, so curation done in the App survives a refresh until `dsops tags pull` collects it:
tags added in the App since the last sync are kept, tags removed in the App stay removed, and everything else follows
the manifest and the current findings.
"""
from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from dsops.core.errors import DataError, UsageError
from dsops.core.io import sha256_json
from dsops.core.manifest import Manifest
from dsops.core.types import Box, Sample
from dsops.curate import fiftyone_db
from dsops.curate.predictions import Predictions
from dsops.ingest.origins import TAG_UNREVIEWED, certainty

GT_FIELD = "ground_truth"
ISSUE_PREFIX = "issue:"
INFO_KEY = "dsops"  # dataset.info[INFO_KEY] = {"manifest": name, "manifest_version": ..., ...}
PRELABEL_FIELD = "prelabel_certainty"   # lowest model-box score of a pre-labelled image (dsops.ingest.origins)
REVIEW_VIEW = "prelabel-review"         # saved view: unreviewed pre-labelled images, least certain first


@dataclass(frozen=True)
class BuildResult:
    dataset: str
    num_samples: int
    added: int
    updated: int
    removed: int
    unchanged: int
    missing_images: int   # image files not found where the manifest's source roots say (the App shows them broken)
    seconds: float
    db: dict

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def issue_tags(findings: Iterable, manifest: Manifest) -> dict[str, set[str]]:
    """Sample key -> {"issue:<code>"} from validation findings (Finding objects or their dicts).

    A finding names its image relative to the source root; with a ``source`` it maps to one sample, without one to
    every sample whose image path matches (one source is the usual case).
    """
    by_image: dict[str, list[str]] = {}
    for s in manifest.samples:
        by_image.setdefault(s.image, []).append(s.key)
    tags: dict[str, set[str]] = {}
    for f in findings:
        get = f.get if isinstance(f, dict) else (lambda k, _f=f: getattr(_f, k, None))
        image, code = get("image"), get("code")
        if not image or not code:
            continue
        source = get("source")
        keys = [f"{source}:{image}"] if source else by_image.get(image, [])
        for k in keys:
            tags.setdefault(k, set()).add(ISSUE_PREFIX + str(code))
    return tags


def to_detection(box: Box, classes: list[str], width: int, height: int, **attrs):
    import fiftyone as fo

    label = classes[box.cls] if 0 <= box.cls < len(classes) else f"class{box.cls}"
    rel = [box.x1 / width, box.y1 / height, box.width / width, box.height / height]
    return fo.Detection(label=label, bounding_box=rel, cls=box.cls, **attrs)


def ground_truth(sample: Sample, classes: list[str]):
    import fiftyone as fo

    return fo.Detections(detections=[
        to_detection(b, classes, sample.width, sample.height, difficult=b.difficult, truncated=b.truncated,
                     **_origin(b))
        for b in sample.boxes])


def _origin(b: Box) -> dict:
    """Pre-labelled boxes (dsops prelabel, re-ingested) show their origin and the model's score as confidence."""
    if b.source is None:
        return {}
    d = {"source": b.source, "reviewed": b.reviewed}
    if b.score is not None:
        d["confidence"] = b.score
    return d


def merge_tags(db_tags: Iterable[str], synced: Iterable[str], wanted: Iterable[str]) -> list[str]:
    """App edits since the last sync (db vs synced) win over what dsops wants now."""
    db_tags, synced, wanted = set(db_tags), set(synced), set(wanted)
    return sorted((wanted | (db_tags - synced)) - (synced - db_tags))


def build_dataset(manifest: Manifest, *, name: str | None = None, findings: Iterable = (),
                  db_dir=None) -> BuildResult:
    """Create or refresh the persistent FiftyOne dataset for ``manifest``; returns what changed.

    ``seconds`` counts the build alone; starting the database is ``db["start_seconds"]``."""
    issues = issue_tags(findings, manifest)
    version = manifest.version
    wanted: dict[str, tuple[Sample, str, str, list[str]]] = {}
    missing = 0
    for s in manifest.samples:
        filepath = os.path.abspath(manifest.image_path(s))  # as the user named it (links not resolved)
        missing += not Path(filepath).is_file()
        tags = sorted(set(s.tags) | issues.get(s.key, set()))
        record = sha256_json({"sample": {**s.to_dict(), "tags": []}, "filepath": filepath,
                              "classes": manifest.classes})
        if s.key in wanted:
            raise DataError(f"sample key {s.key!r} appears twice in manifest {manifest.name!r}",
                            fix="regenerate the manifest with dsops; keys must be unique")
        wanted[s.key] = (s, filepath, record, tags)
    db = fiftyone_db.connect(db_dir)
    start = time.perf_counter()
    name = name or manifest.name
    ds = _open_or_create(name, manifest)
    if any(certainty(s) is not None for s in manifest.samples) and not ds.has_sample_field(PRELABEL_FIELD):
        import fiftyone as fo

        ds.add_sample_field(PRELABEL_FIELD, fo.FloatField)
    keys, records, synced = ds.values(["key", "dsops_record", "dsops_synced_tags"]) if len(ds) else ([], [], [])
    current = {k: (r, t or []) for k, r, t in zip(keys, records, synced)}
    gone = [k for k in current if k not in wanted]
    new = [k for k in wanted if k not in current]
    changed = [k for k in wanted if k in current and (current[k][0] != wanted[k][2] or
                                                      sorted(current[k][1]) != wanted[k][3])]
    if gone:
        ds.delete_samples(ds.select_by("key", gone))
    if new:
        ds.add_samples([_new_sample(wanted[k], manifest, version) for k in new], progress=False)
    if changed:
        for fs in ds.select_by("key", changed).iter_samples(autosave=True, progress=False):
            s, filepath, record, tags = wanted[fs["key"]]
            _fill(fs, s, filepath, record, manifest, version)
            fs.tags = merge_tags(fs.tags, fs["dsops_synced_tags"] or [], tags)
            fs["dsops_synced_tags"] = tags
    if len(ds) and (changed or new or gone or ds.info.get(INFO_KEY, {}).get("manifest_version") != version):
        ds.set_values("manifest_version", [version] * len(ds))
    ds.default_classes = list(manifest.classes)
    ds.info = {**ds.info, INFO_KEY: {"manifest": manifest.name, "manifest_version": version,
                                     "classes": list(manifest.classes), "num_samples": len(manifest.samples)}}
    ds.save()
    return BuildResult(name, len(ds), len(new), len(changed), len(gone), len(wanted) - len(new) - len(changed),
                       missing, time.perf_counter() - start, db.to_dict())


def _open_or_create(name: str, manifest: Manifest):
    import fiftyone as fo

    if fo.dataset_exists(name):
        ds = fo.load_dataset(name)
        owner = ds.info.get(INFO_KEY, {}).get("manifest")
        if owner is None:
            raise UsageError(f"FiftyOne dataset {name!r} exists but was not built by dsops",
                             fix="pass --dataset with another name, or delete that dataset")
        if owner != manifest.name:
            raise UsageError(f"FiftyOne dataset {name!r} belongs to manifest {owner!r}, not {manifest.name!r}",
                             fix="pass --dataset with another name")
        return ds
    ds = fo.Dataset(name, persistent=True)
    for field, ftype in (("key", fo.StringField), ("sha256", fo.StringField), ("source", fo.StringField),
                         ("annotation", fo.StringField), ("subset", fo.StringField), ("split", fo.StringField),
                         ("group", fo.StringField), ("manifest_version", fo.StringField),
                         ("dsops_record", fo.StringField)):
        ds.add_sample_field(field, ftype)
    ds.add_sample_field("dsops_synced_tags", fo.ListField, subfield=fo.StringField)
    ds.add_sample_field(GT_FIELD, fo.EmbeddedDocumentField, embedded_doc_type=fo.Detections)
    ds.create_index("key", unique=True)
    ds.info = {INFO_KEY: {"manifest": manifest.name}}
    ds.save()
    return ds


def _new_sample(item, manifest: Manifest, version: str):
    import fiftyone as fo

    s, filepath, record, tags = item
    fs = fo.Sample(filepath=filepath, tags=list(tags))
    _fill(fs, s, filepath, record, manifest, version)
    fs["dsops_synced_tags"] = list(tags)
    return fs


def _fill(fs, s: Sample, filepath: str, record: str, manifest: Manifest, version: str) -> None:
    import fiftyone as fo

    fs.filepath = filepath
    fs.metadata = fo.ImageMetadata(width=s.width, height=s.height)
    for field in ("key", "sha256", "source", "annotation", "subset", "split", "group"):
        fs[field] = getattr(s, field)
    fs["manifest_version"] = version
    fs["dsops_record"] = record
    fs[GT_FIELD] = ground_truth(s, manifest.classes)
    if PRELABEL_FIELD in fs.field_names or certainty(s) is not None:
        fs[PRELABEL_FIELD] = certainty(s)


def save_review_view(dataset: str) -> int:
    """Save the view REVIEW_VIEW of ``dataset``: its unreviewed pre-labelled images, least certain first; returns
    how many (0: no view saved, an older one removed)."""
    import fiftyone as fo

    ds = fo.load_dataset(dataset)
    if ds.has_saved_view(REVIEW_VIEW):
        ds.delete_saved_view(REVIEW_VIEW)
    if not ds.has_sample_field(PRELABEL_FIELD):
        return 0
    view = ds.match_tags(TAG_UNREVIEWED).sort_by(PRELABEL_FIELD)
    n = len(view)
    if n:
        ds.save_view(REVIEW_VIEW, view, description="pre-labelled images nobody reviewed, least certain first "
                                                    "(lowest model score; no box = 0)")
    return n


# --- predictions ------------------------------------------------------------------------------------------------

def field_slug(run_name: str) -> str:
    """A run folder name as a FiftyOne field suffix (letters, digits, underscore)."""
    slug = re.sub(r"[^0-9A-Za-z_]+", "_", run_name).strip("_").lower()
    return slug if slug and not slug[0].isdigit() else f"run_{slug}"


@dataclass(frozen=True)
class PredictionResult:
    dataset: str
    pred_field: str
    eval_key: str
    num_samples: int      # samples with a predictions record (the evaluated ones)
    tp: int
    fp: int
    fn: int
    map50_95: float
    same_manifest: bool   # the run predicted the manifest version the dataset was last synced from
    seconds: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def add_predictions(name: str, predictions: Predictions, *, run_name: str, iou: float = 0.5,
                    db_dir=None) -> PredictionResult:
    """Put ``predictions`` into dataset ``name`` as field ``pred_<run>`` and evaluate them against the ground truth.

    FiftyOne's ``evaluate_detections`` (COCO-style matching at ``iou``) writes per-sample ``eval_<run>_tp/_fp/_fn``
    counts and a per-box ``eval_<run>`` attribute ("tp"/"fp"/"fn"). Samples absent from the predictions file are left
    out of the evaluation (a run usually predicts one split). Re-adding a run replaces its field and evaluation.
    """
    start = time.perf_counter()
    fiftyone_db.connect(db_dir)
    import fiftyone as fo

    if not fo.dataset_exists(name):
        raise UsageError(f"no FiftyOne dataset named {name!r}", fix="run `dsops view MANIFEST --no-app` first")
    ds = fo.load_dataset(name)
    classes = ds.default_classes or ds.info.get(INFO_KEY, {}).get("classes", [])
    if predictions.classes and classes and list(predictions.classes) != list(classes):
        raise DataError(f"predictions are for classes {predictions.classes}, the dataset has {classes}",
                        file=str(predictions.path), fix="evaluate the run on the manifest it was trained for")
    slug = field_slug(run_name)
    pred_field, eval_key = f"pred_{slug}", f"eval_{slug}"
    keys, widths, heights = ds.values(["key", "metadata.width", "metadata.height"])
    size = {k: (w, h) for k, w, h in zip(keys, widths, heights)}
    unknown = [k for k in predictions.by_key if k not in size]
    if unknown:
        raise DataError(f"{len(unknown)} predicted sample keys are not in dataset {name!r}, e.g. {unknown[0]!r}",
                        file=str(predictions.path), fix="rebuild the dataset from the manifest the run used")
    if eval_key in ds.list_evaluations():
        ds.delete_evaluation(eval_key)
    if ds.has_sample_field(pred_field):
        ds.delete_sample_field(pred_field)
    values = {}
    for key, dets in predictions.by_key.items():
        w, h = size[key]
        values[key] = fo.Detections(detections=[
            to_detection(Box(int(c), *map(float, xyxy)), classes, w, h, confidence=float(p))
            for xyxy, p, c in zip(dets.xyxy, dets.conf, dets.cls)])
    ds.set_values(pred_field, values, key_field="key")
    view = ds.select_by("key", list(predictions.by_key))
    results = view.evaluate_detections(pred_field, gt_field=GT_FIELD, eval_key=eval_key, iou=iou,
                                       classes=list(classes) or None, compute_mAP=True, progress=False)
    tp, fp, fn = (sum(v or 0 for v in view.values(f"{eval_key}_{x}")) for x in ("tp", "fp", "fn"))
    ds.info = {**ds.info, INFO_KEY: {**ds.info.get(INFO_KEY, {}),
                                     "runs": {**ds.info.get(INFO_KEY, {}).get("runs", {}),
                                              slug: {"path": str(predictions.path), "iou": iou}}}}
    ds.save()
    synced, predicted = ds.info.get(INFO_KEY, {}).get("manifest_version") or "", predictions.header["manifest_version"]
    same = bool(synced) and (synced.startswith(predicted) or predicted.startswith(synced))  # short or full hashes
    map_ = float(results.mAP())  # COCO-style mAP@[.5:.95] over the evaluated samples; -1 without ground truth
    return PredictionResult(name, pred_field, eval_key, len(view), tp, fp, fn, map_, same,
                            time.perf_counter() - start)
