"""Exact and near duplicates, their clusters, and duplicates whose boxes disagree (label conflicts).

Exact: equal sha256 of the image bytes. Near: two stages.
1. Candidates: perceptual-hash distance at or under ``threshold``, where the distance of two images is the smallest
   over "A's full-image hash vs any window hash of B" and the reverse (see phash.py), so resized, recompressed and
   slightly cropped copies are candidates. Multi-index hashing (search.py), no all-pairs loop.
2. Geometric check (verify.py): at least ``min_inliers`` ORB matches agree on one similarity transform.
Clusters are connected components over exact and near links (groups.py). The report `dsops dedupe` writes is
dsops.curate.dedupe.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, replace
from typing import Callable, Iterable

import numpy as np

from dsops.core.cpus import usable_cores
from dsops.core.geometry import box_iou
from dsops.core.image import read_image
from dsops.core.manifest import Manifest
from dsops.core.types import Sample
from dsops.similarity import phash, verify
from dsops.similarity.groups import Link, build_groups, exact_links
from dsops.similarity.search import radius_pairs

@dataclass(frozen=True)
class DedupeConfig:
    threshold: int = 10            # max Hamming distance (of 64) for a near-duplicate candidate
    verify: bool = True            # geometric check of candidates; off = hash distance alone decides
    min_inliers: int = 30          # ORB inliers of one similarity transform that make a candidate a near duplicate
    conflict_iou: float = 0.5      # matched boxes of two duplicates overlap at least this much (in one frame)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class NearPair:
    a: int                   # sample indices, a < b
    b: int
    distance: int
    window: int              # index into phash.WINDOWS of the matching window
    window_of: int           # which image the window belongs to (a or b); the other is matched as a whole
    inliers: int | None = None                 # geometric check; None when it was off
    transform: tuple[float, ...] | None = None  # 2x3 row-major, a's pixels -> b's pixels


@dataclass
class DuplicateResult:
    exact: list[Link]
    near: list[NearPair]
    clusters: list[list[int]]       # components of size > 1 over exact + near links
    conflicts: list[dict]
    hashes: np.ndarray              # (N, len(WINDOWS)) uint64
    candidates: int = 0             # hash-distance candidates before the geometric check

    def links(self) -> list[Link]:
        return self.exact + [Link(p.a, p.b, "near", p.distance) for p in self.near]


def hash_manifest(manifest: Manifest, cache: phash.DedupeCache | None = None,
                  progress: Callable[[Iterable], Iterable] | None = None) -> np.ndarray:
    items = [(s.sha256, manifest.image_path(s)) for s in manifest.samples]
    return phash.hash_images(items, cache, progress=progress)


def candidate_pairs(hashes: np.ndarray, threshold: int, sha256: list[str] | None = None) -> list[NearPair]:
    """Every pair (a < b) whose hash distance is <= threshold; pairs of identical bytes (exact duplicates) left out."""
    n, k = hashes.shape
    q, e, d = radius_pairs(hashes[:, 0], hashes.reshape(-1), threshold)
    j, w = e // k, e % k
    keep = q != j
    q, j, w, d = q[keep], j[keep], w[keep], d[keep]
    # Keep the smallest distance per unordered pair (then the smaller window index: the full image first).
    a, b = np.minimum(q, j), np.maximum(q, j)
    order = np.lexsort((w, d, b, a))
    a, b, d, w, j = a[order], b[order], d[order], w[order], j[order]
    first = np.ones(len(a), dtype=bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    out = []
    for ai, bi, di, wi, ji in zip(a[first], b[first], d[first], w[first], j[first]):
        if sha256 is not None and sha256[ai] == sha256[bi]:
            continue
        out.append(NearPair(int(ai), int(bi), int(di), int(wi), int(ji)))
    return out


def verify_candidates(manifest: Manifest, candidates: list[NearPair], min_inliers: int,
                      cache: phash.DedupeCache, progress: Callable[[Iterable], Iterable] | None = None
                      ) -> list[NearPair]:
    """The candidates that pass the geometric check, with their inliers and transform."""
    from concurrent.futures import ThreadPoolExecutor

    import cv2

    samples = manifest.samples

    def features(i: int) -> verify.Features:
        return verify.features(read_image(manifest.image_path(samples[i]), "gray"))

    def ordered(p: NearPair) -> tuple[int, int, bool]:
        # Checks are stored in sha order (smaller sha first), so one entry serves either sample order.
        flip = samples[p.a].sha256 > samples[p.b].sha256
        return (p.b, p.a, flip) if flip else (p.a, p.b, flip)

    todo = [p for p in candidates if cache.pair_key(samples[p.a].sha256, samples[p.b].sha256) not in cache.pairs]
    needed = sorted({i for p in todo for i in (p.a, p.b)})
    # OpenCV releases the GIL in decoding, ORB and matching: threads use every core, in a fixed result order.
    with ThreadPoolExecutor(max_workers=usable_cores()) as pool:
        feats = dict(zip(needed, pool.map(features, needed)))

        def run_check(p: NearPair) -> verify.Check:
            lo, hi, _ = ordered(p)
            return verify.check(feats[lo], feats[hi], phash.WINDOWS[p.window], p.window_of == hi)

        checks = pool.map(run_check, todo)
        for p, c in zip(todo, progress(checks, total=len(todo), desc="check candidates") if progress else checks):
            cache.put_pair(cache.pair_key(samples[p.a].sha256, samples[p.b].sha256), c.to_list())
    feats.clear()
    out = []
    for p in candidates:
        c = verify.Check.from_list(cache.pairs[cache.pair_key(samples[p.a].sha256, samples[p.b].sha256)])
        if not c.confirmed(min_inliers):
            continue
        m = c.transform
        if m is not None and ordered(p)[2]:
            m = tuple(float(x) for x in cv2.invertAffineTransform(np.array(m).reshape(2, 3)).reshape(-1))
        out.append(replace(p, inliers=c.inliers, transform=m))
    return out


def find_duplicates(manifest: Manifest, config: DedupeConfig = DedupeConfig(), *,
                    hashes: np.ndarray | None = None, cache: str | os.PathLike | None = None,
                    progress: Callable[[Iterable], Iterable] | None = None) -> DuplicateResult:
    """``cache``: the sidecar file of hashes and pair checks (see phash.DedupeCache); ``hashes`` skips hashing."""
    samples = manifest.samples
    store = phash.DedupeCache(cache)
    if hashes is None:
        hashes = hash_manifest(manifest, store, progress)
    exact = exact_links(samples)
    near = candidate_pairs(hashes, config.threshold, [s.sha256 for s in samples])
    n_candidates = len(near)
    if config.verify:
        near = verify_candidates(manifest, near, config.min_inliers, store, progress)
    store.save()
    links = exact + [Link(p.a, p.b, "near", p.distance) for p in near]
    clusters = [c for c in build_groups(len(samples), links) if len(c) > 1]
    conflicts = label_conflicts(samples, exact, near, config.conflict_iou, manifest.classes)
    return DuplicateResult(exact, near, clusters, conflicts, hashes, n_candidates)


# --- label conflicts ----------------------------------------------------------------------------------------------

def _normalized(sample: Sample, window: tuple[float, float, float, float] = (0, 0, 1, 1), *,
                pixels: bool = False) -> list[tuple]:
    """Boxes as (cls, x1, y1, x2, y2) in [0, 1] of ``window`` of the image (a crop's own frame), or in pixels."""
    if pixels:
        return [(b.cls, *b.xyxy) for b in sample.boxes]
    x0, y0, x1, y1 = window
    ww, wh = (x1 - x0) * sample.width, (y1 - y0) * sample.height
    ox, oy = x0 * sample.width, y0 * sample.height
    return [(b.cls, (b.x1 - ox) / ww, (b.y1 - oy) / wh, (b.x2 - ox) / ww, (b.y2 - oy) / wh) for b in sample.boxes]


def compare_boxes(a: list[tuple], b: list[tuple], min_iou: float) -> dict | None:
    """None when every box of one matches a box of the other (greedy by IoU); else what disagrees."""
    ious = box_iou([p[1:] for p in a], [q[1:] for q in b])
    pairs = sorted(((float(ious[i, j]), i, j) for i in range(len(a)) for j in range(len(b))), reverse=True)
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


def _mapped(sample: Sample, m: tuple[float, ...]) -> list[tuple]:
    """Boxes of ``sample`` carried through the 2x3 transform ``m``, as the bounding boxes of their corners."""
    out = []
    for b in sample.boxes:
        xs, ys = [], []
        for x, y in ((b.x1, b.y1), (b.x2, b.y1), (b.x1, b.y2), (b.x2, b.y2)):
            xs.append(m[0] * x + m[1] * y + m[2])
            ys.append(m[3] * x + m[4] * y + m[5])
        out.append((b.cls, min(xs), min(ys), max(xs), max(ys)))
    return out


def label_conflicts(samples: list[Sample], exact: list[Link], near: list[NearPair], min_iou: float,
                    classes: list[str]) -> list[dict]:
    """Duplicate pairs whose boxes disagree, each compared in one frame (b's pixels, or a shared crop window)."""
    out = []
    checks = [(l.a, l.b, "exact", None, None) for l in exact] + [(p.a, p.b, "near", p.distance, p) for p in near]
    for a, b, reason, dist, p in checks:
        sa, sb = samples[a], samples[b]
        if p is None:
            na, nb = _normalized(sa), _normalized(sb)
        elif p.transform is not None:
            na, nb = _mapped(sa, p.transform), _normalized(sb, (0, 0, 1, 1), pixels=True)
        else:
            # The whole of one image matched a window of the other: compare boxes in that window's frame.
            window = phash.WINDOWS[p.window]
            na = _normalized(sa, window if p.window_of == a else (0, 0, 1, 1))
            nb = _normalized(sb, window if p.window_of == b else (0, 0, 1, 1))
        diff = compare_boxes(na, nb, min_iou)
        if diff is not None:
            diff["class_pairs"] = [[_cls(classes, x), _cls(classes, y)] for x, y in diff["class_pairs"]]
            out.append({"a": sa.key, "b": sb.key, "reason": reason, **({"distance": dist} if dist is not None else {}),
                        **diff})
    return out


def _cls(classes: list[str], c: int) -> str:
    return classes[c] if 0 <= c < len(classes) else str(c)
