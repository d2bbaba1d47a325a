"""Data cards: ``NAME.md`` with a Hugging Face-style YAML header, the facts of a manifest, and plots beside it.

Everything countable comes from the manifest and the reports (split, dedupe, validation); what no file can tell
(license, intended use, limitations) comes from a card meta YAML (schemas/card.schema.json). Pure function of its
inputs: the same manifest and reports give the same card, so the pipeline can regenerate it and a diff shows what
changed in the data.
"""
from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np

from dsops.core.io import atomic_write_bytes, atomic_write_text
from dsops.core.manifest import Manifest
from dsops.core.types import SPLITS
from dsops.optics.classes import CLASS_WIDTHS
from dsops.split.splitter import split_statistics

BOX_CONVENTION = ("x1, y1, x2, y2 in continuous pixel coordinates, origin at the top-left corner of the top-left "
                  "pixel, x right, y down; width = x2 - x1. A box over the whole W x H image is (0, 0, W, H). "
                  "YOLO's normalized cx, cy, w, h map to it by multiplying with W and H; LabelImg VOC integers are "
                  "read as these coordinates directly.")
FORMAT_NAMES = {"voc": "Pascal VOC XML (LabelImg)", "yolo": "YOLO txt (LabelImg / darknet)",
                "createml": "CreateML JSON", "ultralytics": "Ultralytics data.yaml + YOLO txt",
                "darknet": "darknet list + YOLO txt", "coco": "COCO JSON", "synth": "dsops synth (exact truth)",
                "manifest": "dsops manifest"}


def size_category(n: int) -> str:
    """Hugging Face ``size_categories`` bucket."""
    for limit, name in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"),
                        (1_000_000, "100K<n<1M")):
        if n < limit:
            return name
    return "n>1M"


def _yaml_header(doc: dict) -> str:
    import yaml

    return "---\n" + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=110) + "---\n"


def _table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _plot_box_sizes(manifest: Manifest, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    bins = np.geomspace(2, 2048, 45)
    for split in [*SPLITS, None]:
        sides = [np.sqrt(max(b.area, 0.0)) for s in manifest.samples if s.split == split for b in s.boxes]
        if sides:
            # Shares, not counts, so a small test split's shape compares with train's.
            ax.hist(sides, bins=bins, weights=np.full(len(sides), 1 / len(sides)), histtype="step", linewidth=1.5,
                    label=f"{split or 'no split'} ({len(sides)} boxes)")
    for x in (32, 96):
        ax.axvline(x, color="grey", linestyle=":", linewidth=1)
    ax.set_xscale("log")
    ax.set_xlabel("box side sqrt(area) [px]; dotted: COCO small < 32 <= medium < 96 <= large")
    ax.set_ylabel("share of the split's boxes")
    ax.set_title(f"{manifest.name}: box sizes per split")
    ax.legend(fontsize=8)
    _save(fig, path)


def _plot_image_sizes(manifest: Manifest, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    sizes = Counter((s.width, s.height) for s in manifest.samples)
    wh = np.array(list(sizes.keys()), dtype=float)
    n = np.array(list(sizes.values()), dtype=float)
    ax.scatter(wh[:, 0], wh[:, 1], s=10 + 90 * n / n.max(), alpha=0.5)
    ax.set_xlabel("image width [px]")
    ax.set_ylabel("image height [px]")
    top = ", ".join(f"{w}x{h}: {c}" for (w, h), c in sizes.most_common(3))
    ax.set_title(f"{manifest.name}: {len(sizes)} image sizes (most common {top})", fontsize=9)
    _save(fig, path)


def _save(fig, path: Path) -> None:
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    # No timestamp metadata, so a regenerated plot of the same data has the same bytes.
    fig.savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def render_card(manifest: Manifest, *, meta: dict | None = None, split_report: dict | None = None,
                dedupe_report: dict | None = None, validation: dict | None = None, name: str | None = None
                ) -> tuple[str, dict[str, callable]]:
    """(markdown text, {png file name: writer(path)}) of the card; nothing is written here."""
    meta = dict(meta or {})
    name = name or manifest.name
    stats = split_statistics(manifest.samples, manifest.classes)
    split_counts = Counter(s.split for s in manifest.samples)
    widths = {**CLASS_WIDTHS, **meta.get("class_widths_m", {})}
    formats = sorted({src.format for src in manifest.sources})
    header = {
        "pretty_name": meta.get("title", manifest.name),
        "license": meta.get("license", "unknown"),
        "task_categories": ["object-detection"],
        "size_categories": [size_category(len(manifest.samples))],
        "source_datasets": meta.get("source_datasets", ["original"]),
        "annotations_creators": meta.get("annotation_creators", ["expert-generated"]),
        "tags": meta.get("tags", ["drones", "uav", "object-detection"]),
        "dataset_info": {
            "features": [{"name": "image", "dtype": "image"},
                         {"name": "objects", "sequence": {"bbox": "xyxy pixels", "category": manifest.classes}}],
            "splits": [{"name": k, "num_examples": split_counts[k]} for k in SPLITS if split_counts[k]]
                      or [{"name": "all", "num_examples": len(manifest.samples)}],
        },
        "dsops": {"manifest": manifest.name, "version": manifest.content_hash()},
    }
    boxes = sum(len(s.boxes) for s in manifest.samples)
    md = [_yaml_header(header), f"# {header['pretty_name']}\n"]
    md.append("## Description and intended use\n")
    md.append(meta.get("description", f"{len(manifest.samples)} images with {boxes} boxes of "
                                      f"{len(manifest.classes)} classes.") + "\n")
    if meta.get("intended_use"):
        md.append(f"**Intended use.** {meta['intended_use']}\n")
    lic = f"**License.** {header['license']}" + (f": {meta['license_note']}" if meta.get("license_note") else "")
    md.append(lic + "\n")

    md.append("## Sources and provenance\n")
    md.append(f"- manifest `{manifest.name}`, content version `{manifest.content_hash()}`"
              + (f", made by stage `{manifest.meta['stage']}` from version `{manifest.meta['parent_version']}`"
                 if manifest.meta.get("parent_version") else "") + "\n")
    if meta.get("homepage"):
        md.append(f"- homepage: {meta['homepage']}\n")
    md.append(_table(["source", "format", "subset", "images", "annotations sha256"],
                     [[s.name, s.format, s.subset or "-", sum(1 for x in manifest.samples if x.source == s.name),
                       f"`{s.annotations_sha256}`" if s.annotations_sha256 else "-"] for s in manifest.sources]) + "\n")
    if manifest.meta.get("split_config"):
        cfg = manifest.meta["split_config"]
        md.append(f"\nSplit config (seed {cfg.get('seed')}): "
                  + "; ".join(f"{k}: test {v['test']:.6g}, val {v['val']:.6g}" for k, v in cfg["subsets"].items())
                  + f"; near duplicates {cfg.get('near_duplicates')}.\n")

    md.append("## Annotation format\n")
    md.append(f"- read from: {', '.join(FORMAT_NAMES.get(f, f) for f in formats)}\n"
              f"- tool: {meta.get('annotation_tool', 'not recorded')}\n"
              f"- box convention (dsops manifest): {BOX_CONVENTION}\n")

    md.append("## Classes\n")
    per_class = Counter(b.cls for s in manifest.samples for b in s.boxes)
    md.append(_table(["id", "class", "boxes", "physical width (m)"],
                     [[i, c, per_class[i], _width(widths.get(c))] for i, c in enumerate(manifest.classes)]) + "\n")
    md.append("\nWidths are the span ranging uses (D = W f / (p s)); the table lives in dsops/optics/classes.py.\n")

    md.append("## Counts per subset, split and class\n")
    rows = []
    for sub, splits in stats["counts"].items():
        for split, c in splits.items():
            rows.append([sub or "-", split or "no split", c["images"], c["boxes"], c["background"],
                         ", ".join(f"{k} {v}" for k, v in c["classes"].items()) or "-"])
    md.append(_table(["subset", "split", "images", "boxes", "background images", "boxes per class"], rows) + "\n")

    md.extend(_origin_section(manifest))

    plots = {f"{name}.box_sizes.png": lambda p: _plot_box_sizes(manifest, p),
             f"{name}.image_sizes.png": lambda p: _plot_image_sizes(manifest, p)}
    md.append("## Box and image sizes\n")
    md.append(_table(["split", "small (< 32 px)", "medium", "large (>= 96 px)"],
                     [[k or "no split", v["small"], v["medium"], v["large"]] for k, v in stats["box_sizes"].items()])
              + "\n")
    md.append(f"\n![box sizes]({name}.box_sizes.png)\n\n![image sizes]({name}.image_sizes.png)\n")

    md.append("## Duplicates and leakage audit\n")
    md.extend(_dedupe_section(dedupe_report))
    md.extend(_audit_section(split_report))

    md.append("## Validation summary\n")
    md.append(_validation_section(validation) + "\n")

    md.append("## Known limitations\n")
    lims = list(meta.get("limitations", []))
    unknown = [c for c in manifest.classes if widths.get(c) is None]
    if unknown:
        lims.append(f"no physical width for {', '.join(unknown)}: no distance can be reported for these classes")
    md.append("\n".join(f"- {x}" for x in lims) if lims else "- none recorded")
    md.append("\n\n---\n*Generated by `dsops card`; edit the card meta YAML, not this file.*\n")
    return "\n".join(md), plots


def _origin_section(manifest: Manifest) -> list[str]:
    """Who drew the boxes, when some were pre-labelled by a model (`dsops prelabel`, re-ingested)."""
    from dsops.ingest.origins import ORIGIN_COLUMNS, origin_counts

    rows = origin_counts(manifest.samples)
    if rows is None:
        return []
    order = [k for k in (*SPLITS, None) if k in rows]
    table = [[k or "no split", *(rows[k]["boxes"][c] for c in ORIGIN_COLUMNS), rows[k]["reviewed"],
              rows[k]["unreviewed"]] for k in order]
    return ["## Box origin (pre-labelling)\n",
            _table(["split", *(f"boxes: {c}" for c in ORIGIN_COLUMNS), "pre-labelled images reviewed",
                    "unreviewed"], table) + "\n",
            "\nModel boxes nobody reviewed are the model's guesses; training leaves their images out with "
            "`exclude_unreviewed: true`.\n"]


def _width(w) -> str:
    return "unknown" if w is None else f"{w:g}"


def _dedupe_section(doc: dict | None) -> list[str]:
    if not doc:
        return ["Duplicates: not measured (`dsops dedupe MANIFEST --report R`, then `dsops card --dedupe-report R`).\n"]
    s, c = doc["summary"], doc["config"]
    out = [f"- exact duplicates (sha256): {s['exact_groups']} sets, {s['exact_extra_copies']} extra copies\n"
           f"- near duplicates: {s['near_pairs']} pairs confirmed of {s['candidates']} perceptual-hash candidates "
           f"(distance <= {c['threshold']} of 64 over {len(c['windows'])} crop windows"
           + (f", geometric check >= {c['min_inliers']} ORB inliers" if c["verify"] else ", no geometric check")
           + f"), forming {s['clusters']} clusters of {s['clustered_images']} images (largest {s['largest_cluster']})\n"
           f"- label conflicts (duplicates whose boxes disagree): {s['label_conflicts']} "
           f"{doc.get('conflict_kinds') or ''}\n"]
    if doc.get("planted"):
        p = doc["planted"]
        out.append(f"- planted copies found: {p['found']} of {p['planted']}\n")
    return out


def _audit_section(doc: dict | None) -> list[str]:
    if not doc:
        return ["\nLeakage audit: no split report given (`dsops split ... --report R`, then `--split-report R`).\n"]
    leak = doc["leakage"]
    out = [f"\nLeakage audit of this split: {leak['cross_split_pairs']} cross-split duplicate pairs and "
           f"{leak['straddling_groups']} clips or groups on two sides "
           f"({doc['groups']['multi_image_groups']} linked groups, {doc['groups']['images_in_multi_image_groups']} "
           f"images, largest {doc['groups']['largest']}; links {doc['groups']['links']}).\n"]
    src = doc.get("source_split_audit")
    if src:
        shipped = ", ".join(f"{'in no list' if k == 'None' else k} {v}" for k, v in src.get("split_counts", {}).items())
        out.append(f"\nAudit of the split the data shipped with ({shipped}): "
                   f"**{src['cross_split_pairs']} cross-split near/exact-duplicate pairs**, {src['straddling_groups']} "
                   f"straddling clips/groups.\n")
        if src["pairs"]:
            shown = src["pairs"][:10]
            out.append(_table(["a", "split", "b", "split", "reason", "hash distance"],
                              [[p["a"], p["split_a"], p["b"], p["split_b"], p["reason"], p.get("distance", 0)]
                               for p in shown]) + "\n")
            if len(src["pairs"]) > len(shown):
                out.append(f"\n... and {len(src['pairs']) - len(shown)} more in the split report.\n")
    return out


def _validation_section(doc: dict | None) -> str:
    """From a validation report (schemas/validation-report.schema.json)."""
    if not doc:
        return "Not given (`dsops validate MANIFEST --report R`, then `--validation-report R`)."
    c = doc["counts"]
    im, bx, fd = c["images"], c["boxes"], c["findings"]
    lines = [f"- images: {im['seen']} seen, {im['accepted']} accepted, {im['quarantined']} quarantined, "
             f"{im['background']} background, {im['duplicates']} duplicates",
             f"- boxes: {bx['seen']} seen, {bx['kept']} kept, {bx['dropped']} dropped, {bx['clipped']} clipped",
             f"- findings: {fd['error']} errors, {fd['warning']} warnings, {fd['info']} info"]
    if doc.get("by_code"):
        lines.append("- by code: " + ", ".join(f"`{k}` {v['count']} ({v['severity']})"
                                               for k, v in doc["by_code"].items()))
    return "\n".join(lines)


def write_card(manifest: Manifest, out_dir: str | os.PathLike, **kwargs) -> Path:
    """Write ``out_dir/NAME.md`` and its PNGs; returns the card's path."""
    out_dir = Path(out_dir)
    name = kwargs.get("name") or manifest.name
    text, plots = render_card(manifest, **kwargs)
    for fname, draw in plots.items():
        draw(out_dir / fname)
    path = out_dir / f"{name}.md"
    atomic_write_text(path, text)
    return path
