"""Ultralytics YOLO layout: ``data.yaml`` (path, train/val/test, names as a list or {id: name}) with images/ and
labels/ trees; a label file sits where the image is, with the last ``/images/`` replaced by ``/labels/``.

``path`` in a data.yaml written on another machine usually does not exist here; then the yaml's own folder is
the root (a ``layout-info`` finding says so). Split entries may be folders or list files, as Ultralytics allows.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

from dsops.core.errors import DataError
from dsops.formats import yolo
from dsops.formats.base import (Entry, Layout, Report, inside, is_image_name, is_other_image_name, list_images,
                                safe_child)

NAME = "ultralytics"
SPLITS = {"train": "train", "val": "val", "test": "test"}
YAML_NAMES = ("data.yaml", "data.yml", "dataset.yaml")


def yaml_file(path: Path) -> Path | None:
    if path.is_file() and path.suffix.lower() in (".yaml", ".yml"):
        return path
    if path.is_dir():
        return next((path / n for n in YAML_NAMES if (path / n).is_file()), None)
    return None


def detect(path: Path) -> bool:
    y = yaml_file(path)
    if y is None:
        return False
    import yaml

    try:
        d = yaml.safe_load(y.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        return False
    return isinstance(d, dict) and "names" in d


def _load(yaml_path: Path) -> dict:
    from dsops.core.schema import load_yaml

    d = load_yaml(yaml_path)
    if not isinstance(d, dict):
        raise DataError("data.yaml is not a mapping", file=str(yaml_path), fix="see the Ultralytics dataset docs")
    return d


def _root(yaml_path: Path, d: dict) -> tuple[Path, str | None]:
    base = yaml_path.parent
    p = d.get("path")
    if not p:
        return base, None
    cand = Path(p) if Path(p).is_absolute() else base / p
    if cand.is_dir():
        return Path(os.path.abspath(cand)), None
    return base, f"data.yaml path {p!r} does not exist here; using the yaml's folder {base} as the dataset root"


def layout(path: Path, images=None, classes=None, labels=None) -> Layout:
    y = yaml_file(Path(path))
    if y is None:
        raise DataError("no data.yaml found", file=str(path), fix="point at the data.yaml of the dataset")
    y = Path(os.path.abspath(y))
    root, _ = _root(y, _load(y))
    return Layout(root=root, annotations=y, images=root)


def names(d: dict, yaml_path: Path) -> list[str]:
    n = d.get("names")
    if isinstance(n, list) and all(isinstance(x, str) for x in n):
        out = list(n)
    elif isinstance(n, dict):
        try:
            ids = sorted(int(k) for k in n)
        except (TypeError, ValueError):
            raise DataError("names keys must be integer ids", file=str(yaml_path)) from None
        if ids != list(range(len(ids))):
            raise DataError(f"names ids {ids} are not 0..{len(ids) - 1}", file=str(yaml_path),
                            fix="number the classes from 0 without gaps")
        out = [str(n[k] if k in n else n[str(k)]) for k in ids]
    else:
        raise DataError("names must be a list or a {id: name} mapping", file=str(yaml_path),
                        fix="e.g. names: {0: drone}")
    if "nc" in d and d["nc"] != len(out):
        raise DataError(f"nc is {d['nc']} but names lists {len(out)} classes", file=str(yaml_path),
                        fix="make nc match names (or delete nc)")
    return out


def classes(layout: Layout) -> list[str]:
    return names(_load(layout.annotations), layout.annotations)


def label_path(image: Path) -> Path:
    """Ultralytics' img2label_paths rule."""
    s = str(image)
    sa, sb = f"{os.sep}images{os.sep}", f"{os.sep}labels{os.sep}"
    if sa in s:
        s = sb.join(s.rsplit(sa, 1))
    return Path(s.rsplit(".", 1)[0] + ".txt")


def _split_images(root: Path, spec, rel_yaml: str, report: Report, follow_links: bool = True) -> list[Path]:
    out: list[Path] = []
    for item in spec if isinstance(spec, list) else [spec]:
        p = (safe_child(root, str(item), follow_links=follow_links) if not Path(str(item)).is_absolute()
             else Path(str(item)))
        if p is None or not inside(root, p, follow_links=follow_links):
            report("path-escapes-root", rel_yaml, f"split entry {item!r} is outside the dataset root {root}; "
                   "not followed")
            continue
        if p.is_dir():
            out += list_images(p, recursive=True)
        elif p.is_file() and p.suffix.lower() == ".txt":
            for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
                s = line.strip()
                if not s:
                    continue
                q = safe_child(root, s[2:] if s.startswith("./") else s, follow_links=follow_links)
                if q is None:
                    report("path-escapes-root", Path(os.path.relpath(p, root)).as_posix(),
                           f"{s!r} leaves the dataset root; not followed", line=i)
                elif is_image_name(q.name) or is_other_image_name(q.name):
                    out.append(q)
        else:
            report("annotation-malformed", rel_yaml, f"split entry {item!r} is neither a folder nor a list file "
                   "under the dataset root")
    return out


def read(layout: Layout, report: Report) -> Iterator[Entry]:
    y = layout.annotations
    d = _load(y)
    rel_yaml = layout.rel(y)
    _, note = _root(y, d)
    if note:
        report("layout-info", rel_yaml, note)
    class_names = names(d, y)
    seen: dict[str, str] = {}
    split_dirs = {k: d.get(k) for k in SPLITS if d.get(k)}
    same_train_val = split_dirs.get("train") is not None and split_dirs.get("train") == split_dirs.get("val")
    for key, spec in split_dirs.items():
        split = None if same_train_val else SPLITS[key]
        for img in _split_images(layout.root, spec, rel_yaml, report, layout.follow_links):
            image = layout.rel(img)
            if image in seen:
                if seen[image] != key and not same_train_val:
                    report("layout-info", rel_yaml, f"{image} is listed in both {seen[image]} and {key}; "
                           f"kept in {seen[image]}")
                continue
            seen[image] = key
            lab = label_path(img)
            if not (lab.is_file() or lab.is_symlink()):  # a dangling label link is read, and filed, below
                yield Entry(image, split=split)
                continue
            rel = layout.rel(lab)
            yield Entry(image, rel, yolo.read_label_file(lab, class_names, rel, report, image), split=split)


# --- dataset writer -----------------------------------------------------------------------------------------
def write(manifest, out_dir: str | os.PathLike, *, samples=None, images: str = "copy") -> dict:
    """images/<split>/, labels/<split>/ and data.yaml; without any split, flat images/ and labels/ used as both
    train and val (read back as unsplit)."""
    import yaml

    from dsops import __version__
    from dsops.core.io import atomic_write_text
    from dsops.formats.export import output_names, place_image

    out = Path(os.path.abspath(out_dir))
    samples = list(samples if samples is not None else manifest.samples)
    flat = all(s.split is None for s in samples)
    names_ = output_names(samples)
    splits: dict[str, int] = {}
    n_box = 0
    for s in samples:
        sub = Path() if flat else Path(s.split or "train")
        rel = names_[s.key]
        place_image(manifest.image_path(s), out / "images" / sub / rel, images)
        if s.annotation is not None or s.boxes:
            yolo.write_file((out / "labels" / sub / rel).with_suffix(".txt"), s.boxes, s.width, s.height)
        splits[str(sub)] = splits.get(str(sub), 0) + 1
        n_box += len(s.boxes)
    doc: dict = {"path": str(out)}
    if flat:
        doc["train"] = doc["val"] = "images"
    else:
        doc["train"] = "images/train"
        doc["val"] = "images/val" if "val" in splits else "images/train"
        if "test" in splits:
            doc["test"] = "images/test"
    doc["names"] = dict(enumerate(manifest.classes))
    head = f"# written by dsops {__version__} from manifest {manifest.name} {manifest.version}\n"
    atomic_write_text(out / "data.yaml", head + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    return {"images": len(samples), "boxes": n_box, "out": str(out), "splits": splits}
