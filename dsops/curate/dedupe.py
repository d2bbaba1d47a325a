"""The dedupe report (schemas/dedupe-report.schema.json) and a contact sheet of pairs, from the duplicates that
dsops.similarity.duplicates finds: what `dsops dedupe` and the curate stage write."""
from __future__ import annotations

import os
from collections import Counter

import numpy as np

from dsops.core.image import ImageError, read_image
from dsops.core.manifest import Manifest
from dsops.similarity import phash, verify
from dsops.similarity.duplicates import DedupeConfig, DuplicateResult

KIND = "dsops.dedupe-report"
SCHEMA_VERSION = 1


def dedupe_report(manifest: Manifest, result: DuplicateResult, config: DedupeConfig,
                  seconds: float | None = None) -> dict:
    samples = manifest.samples
    sizes = Counter(len(c) for c in result.clusters)
    exact_sets = {}
    for l in result.exact:
        exact_sets.setdefault(samples[l.a].sha256, {l.a}).add(l.b)
    doc = {
        "kind": KIND, "schema_version": SCHEMA_VERSION, "manifest": manifest.name,
        "manifest_version": manifest.content_hash(),
        "config": {**config.to_dict(), "hash": phash.HASH_VERSION, "verify_recipe": verify.VERIFY_VERSION,
                   "windows": [list(w) for w in phash.WINDOWS]},
        "summary": {
            "images": len(samples),
            "exact_groups": len(exact_sets),
            "exact_extra_copies": sum(len(v) - 1 for v in exact_sets.values()),
            "candidates": result.candidates,
            "near_pairs": len(result.near),
            "clusters": len(result.clusters),
            "clustered_images": sum(len(c) for c in result.clusters),
            "largest_cluster": max((len(c) for c in result.clusters), default=0),
            "label_conflicts": len(result.conflicts),
        },
        "cluster_sizes": {str(k): v for k, v in sorted(sizes.items())},
        "distance_histogram": [int(x) for x in np.bincount([p.distance for p in result.near],
                                                            minlength=config.threshold + 1)],
        "clusters": [{"id": i, "size": len(c), "members": [samples[m].key for m in c]}
                     for i, c in enumerate(sorted(result.clusters, key=lambda c: (-len(c), c[0])))],
        "conflict_kinds": dict(sorted(Counter(c["kind"] for c in result.conflicts).items())),
        "pairs": [{"a": samples[p.a].key, "b": samples[p.b].key, "reason": "near", "distance": p.distance,
                   "window": p.window, "window_of": samples[p.window_of].key,
                   **({"inliers": p.inliers} if p.inliers is not None else {})} for p in result.near]
                 + [{"a": samples[l.a].key, "b": samples[l.b].key, "reason": "exact", "distance": 0}
                    for l in result.exact],
        "conflicts": result.conflicts,
    }
    if seconds is not None:
        doc["seconds"] = round(seconds, 3)
    return doc


def contact_sheet(manifest: Manifest, pairs: list[tuple[str, str, str]], path: str | os.PathLike, *,
                  cell: tuple[int, int] = (180, 130), max_rows: int = 16) -> None:
    """A PNG of image pairs side by side with a caption each, to judge a threshold by eye.

    ``pairs``: (sample key a, sample key b, caption)."""
    import cv2

    from dsops.core.io import atomic_write_bytes

    by_key = {s.key: s for s in manifest.samples}
    w, h = cell
    rows = []
    for a, b, caption in pairs[:max_rows]:
        tiles = []
        for key in (a, b):
            try:
                img = read_image(manifest.image_path(by_key[key]), "bgr")
            except ImageError:
                img = None  # a sheet of pairs still draws; the missing tile is black
            tiles.append(cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA) if img is not None
                         else np.zeros((h, w, 3), np.uint8))
        row = np.hstack([tiles[0], np.full((h, 4, 3), 255, np.uint8), tiles[1]])
        bar = np.full((16, row.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, caption[:70], (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(np.vstack([bar, row, np.full((4, row.shape[1], 3), 255, np.uint8)]))
    if not rows:
        rows = [np.full((h, 2 * w + 4, 3), 255, np.uint8)]
    ok, png = cv2.imencode(".png", np.vstack(rows))
    atomic_write_bytes(path, png.tobytes())
