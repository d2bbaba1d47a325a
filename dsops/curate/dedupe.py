"""Exact and near duplicates, their clusters, and duplicates whose boxes disagree (label conflicts).

Exact: equal sha256 of the image bytes. Near: perceptual-hash distance at or under a threshold, where the distance
of two images is the smallest over "A's full-image hash vs any window hash of B" and the reverse (see phash.py), so
resized, recompressed and slightly cropped copies are found. The search is multi-index hashing (search.py), no
all-pairs loop. Clusters are connected components over both kinds of link.
"""
from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from dsops.core.manifest import Manifest
from dsops.core.types import Box, Sample
from dsops.curate import phash
from dsops.curate.search import radius_pairs
from dsops.split.groups import Link, build_groups, exact_links

KIND = "dsops.dedupe-report"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class DedupeConfig:
    threshold: int = 8             # max Hamming distance (of 64) for a near duplicate
    conflict_iou: float = 0.5      # matched boxes of two duplicates overlap at least this much (in shared frame)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class NearPair:
    a: int                   # sample indices, a < b
    b: int
    distance: int
    window: int              # index into phash.WINDOWS of the matching window
    window_of: int           # which image the window belongs to (a or b); the other is matched as a whole


@dataclass
class DuplicateResult:
    exact: list[Link]
    near: list[NearPair]
    clusters: list[list[int]]       # components of size > 1 over exact + near links
    conflicts: list[dict]
    hashes: np.ndarray              # (N, len(WINDOWS)) uint64

    def links(self) -> list[Link]:
        return self.exact + [Link(p.a, p.b, "near", p.distance) for p in self.near]


def hash_manifest(manifest: Manifest, cache: str | os.PathLike | None = None,
                  progress: Callable[[Iterable], Iterable] | None = None) -> np.ndarray:
    items = [(s.sha256, manifest.image_path(s)) for s in manifest.samples]
    return phash.hash_images(items, phash.HashCache(cache), progress=progress)


def near_pairs(hashes: np.ndarray, threshold: int, sha256: list[str] | None = None) -> list[NearPair]:
    """Every pair (a < b) whose distance is <= threshold; pairs of identical bytes (exact duplicates) left out."""
    n, k = hashes.shape
    q, e, d = radius_pairs(hashes[:, 0], hashes.reshape(-1), threshold)
    j, w = e // k, e % k
    keep = q != j
    q, j, w, d = q[keep], j[keep], w[keep], d[keep]
    # Keep the smallest distance per unordered pair (then the smaller window index: the full image first).
    a, b = np.minimum(q, j), np.maximum(q, j)
    order = np.lexsort((w, d, b, a))
    a, b, d, w, q, j = a[order], b[order], d[order], w[order], q[order], j[order]
    first = np.ones(len(a), dtype=bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    out = []
    for ai, bi, di, wi, ji in zip(a[first], b[first], d[first], w[first], j[first]):
        if sha256 is not None and sha256[ai] == sha256[bi]:
            continue
        out.append(NearPair(int(ai), int(bi), int(di), int(wi), int(ji)))
    return out


def find_duplicates(manifest: Manifest, config: DedupeConfig = DedupeConfig(), *,
                    hashes: np.ndarray | None = None, cache: str | os.PathLike | None = None,
                    progress: Callable[[Iterable], Iterable] | None = None) -> DuplicateResult:
    samples = manifest.samples
    if hashes is None:
        hashes = hash_manifest(manifest, cache, progress)
    exact = exact_links(samples)
    near = near_pairs(hashes, config.threshold, [s.sha256 for s in samples])
    links = exact + [Link(p.a, p.b, "near", p.distance) for p in near]
    clusters = [c for c in build_groups(len(samples), links) if len(c) > 1]
    conflicts = label_conflicts(samples, exact, near, config.conflict_iou, manifest.classes)
    return DuplicateResult(exact, near, clusters, conflicts, hashes)


# --- label conflicts ----------------------------------------------------------------------------------------------

def _normalized(sample: Sample, window: tuple[float, float, float, float] = (0, 0, 1, 1)) -> list[tuple]:
    """Boxes as (cls, x1, y1, x2, y2) in [0, 1] of ``window`` of the image (a crop's own frame)."""
    x0, y0, x1, y1 = window
    ww, wh = (x1 - x0) * sample.width, (y1 - y0) * sample.height
    ox, oy = x0 * sample.width, y0 * sample.height
    return [(b.cls, (b.x1 - ox) / ww, (b.y1 - oy) / wh, (b.x2 - ox) / ww, (b.y2 - oy) / wh) for b in sample.boxes]


def _iou(p: tuple, q: tuple) -> float:
    ix = max(0.0, min(p[3], q[3]) - max(p[1], q[1]))
    iy = max(0.0, min(p[4], q[4]) - max(p[2], q[2]))
    inter = ix * iy
    union = (p[3] - p[1]) * (p[4] - p[2]) + (q[3] - q[1]) * (q[4] - q[2]) - inter
    return inter / union if union > 0 else 0.0


def compare_boxes(a: list[tuple], b: list[tuple], min_iou: float) -> dict | None:
    """None when every box of one matches a box of the other (greedy by IoU); else what disagrees."""
    pairs = sorted(((_iou(p, q), i, j) for i, p in enumerate(a) for j, q in enumerate(b)), reverse=True)
    used_a, used_b, class_diff = set(), set(), []
    for iou, i, j in pairs:
        if iou < min_iou or i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        if a[i][0] != b[j][0]:
            class_diff.append((a[i][0], b[j][0]))
    unmatched_a, unmatched_b = len(a) - len(used_a), len(b) - len(used_b)
    if not (class_diff or unmatched_a or unmatched_b):
        return None
    kind = "class" if class_diff else ("count" if len(a) != len(b) else "geometry")
    return {"kind": kind, "boxes": [len(a), len(b)], "unmatched": [unmatched_a, unmatched_b],
            "class_pairs": [list(c) for c in class_diff]}


def label_conflicts(samples: list[Sample], exact: list[Link], near: list[NearPair], min_iou: float,
                    classes: list[str]) -> list[dict]:
    out = []
    checks = [(l.a, l.b, "exact", None, (0, 0, 1, 1), None) for l in exact]
    checks += [(p.a, p.b, "near", p.distance, phash.WINDOWS[p.window], p.window_of) for p in near]
    for a, b, reason, dist, window, window_of in checks:
        sa, sb = samples[a], samples[b]
        # The whole of one image matched a window of the other: compare boxes in that window's frame.
        na = _normalized(sa, window if window_of == a else (0, 0, 1, 1))
        nb = _normalized(sb, window if window_of == b else (0, 0, 1, 1))
        diff = compare_boxes(na, nb, min_iou)
        if diff is not None:
            diff["class_pairs"] = [[_cls(classes, x), _cls(classes, y)] for x, y in diff["class_pairs"]]
            out.append({"a": sa.key, "b": sb.key, "reason": reason, **({"distance": dist} if dist is not None else {}),
                        **diff})
    return out


def _cls(classes: list[str], c: int) -> str:
    return classes[c] if 0 <= c < len(classes) else str(c)


# --- report -------------------------------------------------------------------------------------------------------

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
        "config": {**config.to_dict(), "hash": phash.HASH_VERSION, "windows": [list(w) for w in phash.WINDOWS]},
        "summary": {
            "images": len(samples),
            "exact_groups": len(exact_sets),
            "exact_extra_copies": sum(len(v) - 1 for v in exact_sets.values()),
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
        "pairs": [{"a": samples[p.a].key, "b": samples[p.b].key, "reason": "near", "distance": p.distance,
                   "window": p.window, "window_of": samples[p.window_of].key} for p in result.near]
                 + [{"a": samples[l.a].key, "b": samples[l.b].key, "reason": "exact", "distance": 0}
                    for l in result.exact],
        "conflicts": result.conflicts,
    }
    if seconds is not None:
        doc["seconds"] = round(seconds, 3)
    return doc
