"""Ingest: annotation sources -> one manifest plus a report in which nothing is lost silently.

Readers (dsops.formats) parse annotation files and file findings; this module checks every image (thread pool),
converts raw boxes to core Boxes in continuous pixel coordinates, applies the class map and the edge tolerance,
quarantines every image with an ERROR finding and counts every box it does not keep, with the reason.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from dsops.core.errors import UsageError
from dsops.core import codes
from dsops.core.boxrules import check_box
from dsops.core.codes import Reporter, finding
from dsops.core.io import sha256_file, sha256_json
from dsops.core.manifest import Manifest
from dsops.core.progress import progress_bar
from dsops.core.types import SPLITS, SUBSETS, Box, Sample, Source
from dsops import formats
from dsops.formats.base import Entry, Layout, RawBox, dangling, dangling_message, inside, list_images
from dsops.formats.ultralytics import yaml_file as ultralytics_yaml
from dsops.ingest import images, origins
from dsops.ingest.classmap import DROP, ClassMap
from dsops.ingest.report import DroppedBox, Quarantined, Report


@dataclass
class SourceSpec:
    """One annotation source. ``path``: the annotation folder (VOC, YOLO, CreateML), a data.yaml (Ultralytics),
    a list file (darknet) or a COCO JSON. ``images``: where the images are (default: beside the annotations).
    ``classes``: the class-names file (YOLO/darknet; default classes.txt). ``labels``: darknet's label folder.
    ``split``: the split every image of this source belongs to (a dataset kept as train/ val/ test/ folders);
    a folder holding such split folders is expanded into one source per split by ``expand_split_folders``."""

    path: str
    format: str = "auto"
    subset: str | None = None
    images: str | None = None
    classes: str | None = None
    labels: str | None = None
    name: str | None = None
    split: str | None = None

    def __post_init__(self):
        if self.subset is not None and self.subset not in SUBSETS:
            raise UsageError(f"subset {self.subset!r} is not one of {', '.join(SUBSETS)}",
                             fix="tag each source `custom` or `generalization` (the paper's two subsets)")
        if self.split is not None and self.split not in SPLITS:
            raise UsageError(f"split {self.split!r} is not one of {', '.join(SPLITS)}", file=self.path,
                             fix="give the source's split as train, val or test")
        self.path = str(self.path)
        for k in ("images", "classes", "labels"):
            if getattr(self, k) is not None:
                setattr(self, k, str(getattr(self, k)))


@dataclass
class IngestConfig:
    name: str
    sources: list[SourceSpec]
    class_map: ClassMap | None = None
    decode: bool = True
    hair_fraction: float = codes.HAIR_FRACTION
    hair_px: float = codes.HAIR_PX
    workers: int = field(default_factory=lambda: max(1, min(8, os.cpu_count() or 1)))
    follow_links: bool = True   # follow symlinks the user made in the tree (False: --no-follow-links, strict)

    def to_dict(self) -> dict:
        return {"name": self.name, "sources": [asdict(s) for s in self.sources],
                "class_map": self.class_map.to_dict() if self.class_map else None, "decode": self.decode,
                "hair_fraction": self.hair_fraction, "hair_px": self.hair_px, "follow_links": self.follow_links}


def _source_name(spec: SourceSpec, layout: Layout, taken: set[str]) -> str:
    base = spec.name or (layout.root.name or "source")
    name, i = base, 2
    while name in taken:
        name, i = f"{base}-{i}", i + 1
    return name


def _resolve(spec: SourceSpec, follow_links: bool) -> tuple[str, Layout]:
    path = Path(spec.path)
    if not path.exists():
        if dangling(path):
            raise UsageError(dangling_message(path, spec.path), file=spec.path,
                             fix="restore the link's target or re-create the link")
        raise UsageError("source not found", file=spec.path, fix="check the path (a folder, data.yaml, list or JSON)")
    fmt = formats.detect(path) if spec.format == "auto" else spec.format
    layout = formats.get(fmt).layout(path, spec.images, spec.classes, spec.labels)
    layout.follow_links = follow_links
    if not layout.images.is_dir():
        if dangling(layout.images):
            raise UsageError(dangling_message(layout.images, str(layout.images)), file=str(layout.images),
                             fix="restore the link's target or re-create the link")
        raise UsageError("image folder not found", file=str(layout.images),
                         fix="pass --images with the folder that holds the images")
    return fmt, layout


# Folder names LabelImg users (and Roboflow / Kaggle exports) keep their splits in -> the dsops split.
SPLIT_FOLDERS = {"train": "train", "training": "train", "val": "val", "valid": "val", "validation": "val",
                 "test": "test", "testing": "test"}
_ANN_FOLDERS = ("labels", "annotations", "Annotations")
_IMG_FOLDERS = ("images", "JPEGImages")


def _has_images(folder: Path) -> bool:
    return folder.is_dir() and bool(list_images(folder))


def _split_pair(folder: Path) -> tuple[Path, Path] | None:
    """(annotation folder, image folder) of one split folder: flat (images + XML/txt side by side) or with
    images/ and labels/ (annotations/, Annotations/, JPEGImages/) inside it."""
    if _has_images(folder):
        ann = next((folder / a for a in _ANN_FOLDERS if (folder / a).is_dir()), folder)
        return ann, folder
    img = next((folder / i for i in _IMG_FOLDERS if _has_images(folder / i)), None)
    if img is None:
        return None
    return next((folder / a for a in _ANN_FOLDERS if (folder / a).is_dir()), img), img


def split_folders(path: Path) -> dict[str, tuple[Path, Path]]:
    """``{split: (annotations, images)}`` when ``path`` is the parent of split folders: LabelImg-style
    ``train/ val/ test/`` siblings (each flat or with images/ + labels/), or ``images/<split>`` beside
    ``labels/<split>`` (the Ultralytics tree without a data.yaml). Empty when ``path`` is not such a parent."""
    if not path.is_dir() or _has_images(path) or ultralytics_yaml(path):
        return {}
    out: dict[str, tuple[Path, Path]] = {}
    for child in sorted(path.iterdir(), key=lambda p: p.name):
        split = SPLIT_FOLDERS.get(child.name.lower())
        pair = _split_pair(child) if split and child.is_dir() else None
        if pair and split not in out:
            out[split] = pair
    if out:
        return {k: out[k] for k in SPLITS if k in out}
    img_root = next((path / i for i in _IMG_FOLDERS if (path / i).is_dir()), None)
    ann_root = next((path / a for a in _ANN_FOLDERS if (path / a).is_dir()), None)
    if img_root is not None and ann_root is not None:
        for child in sorted(img_root.iterdir(), key=lambda p: p.name):
            split = SPLIT_FOLDERS.get(child.name.lower())
            if split and split not in out and _has_images(child) and (ann_root / child.name).is_dir():
                out[split] = (ann_root / child.name, child)
    return {k: out[k] for k in SPLITS if k in out}  # train, val, test: the order of sources (and new classes)


def expand_split_folders(spec: SourceSpec) -> list[SourceSpec]:
    """One source per split folder when ``spec.path`` is their parent (see ``split_folders``); else ``[spec]``.
    A classes file shared by the splits may sit in the parent; one per split folder is used when present."""
    if spec.images is not None:
        return [spec]
    path = Path(spec.path)
    found = split_folders(path)
    if not found:
        return [spec]
    if spec.split is not None:
        raise UsageError(f"{spec.path} holds split folders ({', '.join(found)}); --split {spec.split} would "
                         "override all of them", file=spec.path,
                         fix="drop --split to keep the folders' splits, or point at one split folder")
    base = spec.name or path.name or "source"
    shared = spec.classes or next((str(path / n) for n in ("classes.txt", "obj.names") if (path / n).is_file()),
                                  None)
    out = []
    for split, (ann, img) in found.items():
        own = any((d / "classes.txt").is_file() for d in (ann, img, Path(os.path.commonpath([ann, img]))))
        out.append(SourceSpec(str(ann), spec.format, spec.subset, str(img),
                              spec.classes if spec.classes else (None if own else shared), spec.labels,
                              f"{base}-{split}", split))
    return out


def ingest(specs: list[SourceSpec], *, name: str, class_map: ClassMap | None = None, decode: bool = True,
           progress: bool = True, **options) -> tuple[Manifest, Report]:
    """Read every source, check everything, return the manifest of accepted images and the balanced report."""
    config = IngestConfig(name, list(specs), class_map, decode, **options)
    return run(config, progress=progress)


def run(config: IngestConfig, *, progress: bool = True) -> tuple[Manifest, Report]:
    t0 = time.perf_counter()
    if not config.sources:
        raise UsageError("no sources to ingest", fix="give at least one annotation folder or file")
    report = Report(config.name, config.to_dict())
    sources: list[Source] = []
    per_source: list[tuple[Source, Layout, list[Entry], list[str] | None, Reporter]] = []
    taken: set[str] = set()
    expanded = [expand_split_folders(given) for given in config.sources]
    # no name given: the first source's; a folder of split folders names the dataset itself (not "NAME-train")
    default_name = (config.sources[0].name or Path(config.sources[0].path).name) if len(expanded[0]) > 1 or \
        expanded[0][0] is not config.sources[0] else None
    for spec in [s for group in expanded for s in group]:
        fmt, layout = _resolve(spec, config.follow_links)
        src_name = _source_name(spec, layout, taken)
        taken.add(src_name)
        mod = formats.get(fmt)
        report_fn = Reporter(lambda f, src=src_name: report.findings.append((src, f)))
        declared = mod.classes(layout) if hasattr(mod, "classes") else None
        entries = _claim_once(list(mod.read(layout, report_fn)), source_name=src_name, rep=report_fn,
                              report=report)
        if spec.split is not None:
            _set_split(entries, spec.split, layout, report_fn)
        if not entries:
            raise UsageError(f"no images and no annotations found for this {fmt} source", file=spec.path,
                             fix="point at the annotation folder or file, and --images at the images")
        if not any(e.annotation for e in entries):
            report_fn("source-without-annotations", layout.rel(layout.annotations) or ".",
                      f"{len(entries)} images but no {fmt} annotation file in {layout.annotations}")
        ann_files = sorted({e.annotation for e in entries if e.annotation})
        ann_hash = sha256_json([[a, _hash_or_none(layout.root / a)] for a in ann_files])
        source = Source(src_name, str(layout.root), fmt, spec.subset, ann_hash, _dvc_hashes(layout))
        sources.append(source)
        per_source.append((source, layout, entries, declared, report_fn))

    # Check every image once, in parallel (cv2 decode and hashing release the GIL).
    jobs = [(layout, e) for _, layout, entries, _, _ in per_source for e in entries if e.image is not None]
    infos = _check_images(jobs, config.decode, config.workers, progress)

    classes = _class_order(config.class_map, per_source)
    samples: list[Sample] = []
    info_iter = iter(infos)
    for source, layout, entries, _, rep in per_source:
        for entry in entries:
            report.annotation_files += entry.annotation is not None
            if entry.image is None:
                _orphan(entry, source, rep, report)
                continue
            info = next(info_iter)
            sample = _build(entry, info, source, config, classes, rep, report)
            if sample is not None:
                samples.append(sample)
    _flag_duplicates(samples, report)
    # files `dsops prelabel` wrote: each box's origin (human / model / model-edited) and the deleted ones
    samples, report.review = origins.apply(samples, {src.name: lay for src, lay, *_ in per_source}, classes,
                                          config.class_map)
    if not config.name:
        config.name = report.name = default_name or sources[0].name
        report.config = config.to_dict()
    # a class map listing `classes` fixes the ids; otherwise classes no box uses are still kept (they have ids)
    manifest = Manifest(config.name, classes, sources, samples,
                        {"ingest": {"config": config.to_dict(), "counts": report.counts(),
                                    **({"review": report.review["counts"]} if report.review else {})}})
    report.set_by_source(sources, samples)
    report.manifest_version = manifest.content_hash()
    report.elapsed_s = time.perf_counter() - t0
    return manifest, report


def _dvc_hashes(layout: Layout) -> dict | None:
    """``{folder: md5}`` for the source's image / annotation folders (or a folder above them, inside the root)
    that a DVC file tracks (``images.dvc`` beside ``images/``): which DVC version of the data was ingested."""
    import yaml

    out = {}
    for folder in dict.fromkeys((layout.images, layout.annotations)):
        for d in (folder, *folder.parents):
            dvc_file = d.with_name(d.name + ".dvc")
            if d.name and dvc_file.is_file():
                try:
                    outs = (yaml.safe_load(dvc_file.read_text(encoding="utf-8")) or {}).get("outs") or []
                    md5 = next((o.get("md5") for o in outs if isinstance(o, dict) and o.get("path") == d.name),
                               None)
                except (yaml.YAMLError, OSError, AttributeError):
                    md5 = None
                if md5:
                    out[layout.rel(d) or "."] = str(md5)
                break
            if d == layout.root or not inside(layout.root, d, follow_links=True):
                break
    return out or None


def _set_split(entries: list[Entry], split: str, layout: Layout, rep) -> None:
    """The source's split (from the config, --split or its folder) for every image of it."""
    moved = sum(1 for e in entries if e.image is not None and e.split not in (None, split))
    if moved:
        rep("layout-info", layout.rel(layout.annotations) or ".", f"{moved} images the layout puts in another "
            f"split are put in {split}, the split given for this source")
    for e in entries:
        e.split = split


def _hash_or_none(path: Path) -> str | None:
    try:
        return sha256_file(path)
    except OSError:
        return None


def _check_images(jobs, decode: bool, workers: int, progress: bool) -> list[images.ImageInfo]:
    def one(job):
        layout, entry = job
        return images.check(layout.root / entry.image, (layout.root, layout.images), decode=decode,
                            follow_links=layout.follow_links)

    bar = progress_bar(total=len(jobs), desc="checking images", unit="img", enabled=progress and len(jobs) >= 500)
    out = []
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for info in pool.map(one, jobs):
            out.append(info)
            bar.update()
    bar.close()
    return out


def _class_order(class_map: ClassMap | None, per_source) -> list[str]:
    if class_map is not None and class_map.classes is not None:
        return list(class_map.classes)
    order: dict[str, None] = {}

    def add(label):
        if label is None:
            return
        mapped = class_map.apply(label) if class_map else label
        if mapped is not DROP:
            order.setdefault(mapped, None)

    for _, _, entries, declared, _ in per_source:
        for label in declared or ():
            if label:
                add(label)
        for e in entries:
            for b in e.boxes:
                if b.drop is None:
                    add(b.label)
    return list(order)


def _orphan(entry: Entry, source: Source, rep, report: Report) -> None:
    report.orphan_annotations += 1
    rep("annotation-without-image", entry.annotation, f"no image found for this annotation "
        f"({len(entry.boxes)} box(es) dropped)")
    for b in entry.boxes:
        report.boxes_seen += 1
        report.dropped.append(DroppedBox(source.name, entry.annotation, b.drop or "annotation-without-image",
                                         None, b.line, b.element, b.label))


def _claim_once(entries: list[Entry], *, source_name: str, rep, report: Report) -> list[Entry]:
    """One entry per image. A second annotation file for an image is an error against that image (the two files
    disagree, so the image is quarantined); the second file's boxes are counted and dropped here."""
    owner: dict[str, str | None] = {}
    out = []
    for e in entries:
        if e.image is not None and e.image in owner:
            report.annotation_files += 1
            rep("annotation-conflict", e.annotation or e.image, f"{e.image} is already annotated by "
                f"{owner[e.image]}", image=e.image)
            for b in e.boxes:
                report.boxes_seen += 1
                report.dropped.append(DroppedBox(source_name, e.annotation or e.image, "annotation-conflict",
                                                 e.image, b.line, b.element, b.label))
            continue
        if e.image is not None:
            owner[e.image] = e.annotation
        out.append(e)
    return out


def _build(entry: Entry, info: images.ImageInfo, source: Source, config: IngestConfig, classes: list[str],
           rep: Reporter, report: Report) -> Sample | None:
    image, ann = entry.image, entry.annotation
    file = ann or image
    report.images_seen += 1
    for code, msg in info.problems:
        rep(code, image, msg, image=image)
    W, H = info.width, info.height
    if W and H and entry.declared_size and entry.declared_size != (W, H):
        if entry.declared_size == (0, 0):
            rep("voc-bad-size", ann, "<size> is 0x0; the real image size is used", element="size", image=image)
        else:
            rep("size-mismatch", ann, f"the annotation says {entry.declared_size[0]}x{entry.declared_size[1]}, "
                f"the image is {W}x{H}", element="size", image=image)
    kept: list[Box] = []
    box_reasons: list[str | None] = []
    clipped = 0
    for i, rb in enumerate(entry.boxes):
        report.boxes_seen += 1
        reason, box, was_clipped = _box(rb, i, W, H, config, classes, kept, file, image, rep)
        box_reasons.append(reason)
        if box is not None:
            kept.append(box)
            clipped += was_clipped
    errors = sorted(rep.errors.get(image, ()))
    if errors:
        report.quarantined.append(Quarantined(source.name, image, errors, ann))
        for rb, reason in zip(entry.boxes, box_reasons):
            report.dropped.append(DroppedBox(source.name, file, reason or "image-quarantined", image, rb.line,
                                             rb.element, rb.label))
        return None
    for rb, reason in zip(entry.boxes, box_reasons):
        if reason is not None:
            report.dropped.append(DroppedBox(source.name, file, reason, image, rb.line, rb.element, rb.label))
    report.images_accepted += 1
    report.boxes_kept += len(kept)
    report.boxes_clipped += clipped
    if not kept:
        report.background += 1
        if ann is None:
            rep("image-without-annotation", image, "no annotation file; kept as a background image", image=image)
        elif not entry.boxes:
            rep("image-without-boxes", ann, "the annotation has no boxes; kept as a background image", image=image)
    tags = [f"exif-orientation:{info.orientation}"] if info.orientation != 1 else []
    return Sample(image, info.sha256, W, H, tuple(kept), source.name, ann, source.subset, entry.split,
                  tags=tuple(tags))


def _box(rb: RawBox, i: int, W, H, config: IngestConfig, classes: list[str], kept: list[Box], file: str,
         image: str, rep):
    """(drop reason or None, Box, clipped?) for one raw box; files the finding for whatever is wrong."""
    if rb.drop is not None:
        return rb.drop, None, False
    label = rb.label
    if config.class_map is not None:
        mapped = config.class_map.apply(label)
        if mapped is DROP:
            rep("class-dropped", file, f"class {label!r} is dropped by the class map", line=rb.line,
                element=rb.element, image=image)
            return "class-dropped", None, False
        label = mapped
    if label not in classes:
        rep("class-unknown", file, f"class {label!r} is not in the class list {classes}", line=rb.line,
            element=rb.element, image=image)
        return "class-unknown", None, False
    if W is None:  # the image failed its checks (an error is filed); the box goes with the image
        return None, None, False
    xyxy = (rb.x1 * W, rb.y1 * H, rb.x2 * W, rb.y2 * H) if rb.normalized else (rb.x1, rb.y1, rb.x2, rb.y2)
    where = dict(line=rb.line, element=rb.element, image=image)
    check = check_box(i, classes.index(label), xyxy, W, H, tol_x=max(config.hair_px, config.hair_fraction * W),
                      tol_y=max(config.hair_px, config.hair_fraction * H), kept=kept, label=label)
    for code, message in check.findings:
        pixels = code == "box-outside-image" and rb.normalized and \
            max(abs(rb.x1), abs(rb.y1), abs(rb.x2), abs(rb.y2)) > 2
        rep(code, file, message, **where, fix=PIXELS_FIX if pixels else None)
    if check.drop is not None:
        return check.drop, None, False
    return None, Box(classes.index(label), *check.xyxy, rb.difficult, rb.truncated), check.clipped


PIXELS_FIX = ("YOLO values are fractions of the image size, but these look like pixels: divide cx and w by the "
              "image width, cy and h by its height")


def _flag_duplicates(samples: list[Sample], report: Report) -> None:
    """Tag byte-identical images (both kept, the later ones point at the first) and file a warning for each."""
    first: dict[str, Sample] = {}
    for i, s in enumerate(samples):
        if s.sha256 in first:
            orig = first[s.sha256]
            samples[i] = s.replace(tags=list(s.tags) + [f"duplicate-of:{orig.key}"])
            report.duplicate_images += 1
            report.findings.append((s.source, finding("image-duplicate", s.image, f"same bytes as {orig.key}",
                                                      image=s.image)))
        else:
            first[s.sha256] = s
