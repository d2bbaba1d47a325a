"""Assign whole groups to splits, stratified by (class, COCO box size), hitting target image counts.

Groups are placed largest first (ties in a seeded order); each goes to the split, among those with room for it, whose
strata are furthest from their targets *relative to the target* (so the small test split gets its share early and
the strata interleave like a largest-remainder apportionment). Singletons come last and fill the targets exactly.
"""
from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass

from dsops.core.types import Sample

# COCO's area ranges (pixels^2): small < 32^2 <= medium < 96^2 <= large.
SIZE_BUCKETS = ("small", "medium", "large")
BACKGROUND = "background"


def size_bucket(area: float) -> str:
    if area < 32 ** 2:
        return "small"
    if area < 96 ** 2:
        return "medium"
    return "large"


def sample_strata(sample: Sample, classes: list[str]) -> Counter:
    """One count per box in stratum ``class/size``; a background image counts once as ``background``."""
    if not sample.boxes:
        return Counter({BACKGROUND: 1})
    return Counter(f"{_name(classes, b.cls)}/{size_bucket(b.area)}" for b in sample.boxes)


def _name(classes: list[str], cls: int) -> str:
    return classes[cls] if 0 <= cls < len(classes) else str(cls)


@dataclass(frozen=True)
class Group:
    id: int                  # smallest sample index in the group
    members: tuple[int, ...]
    strata: Counter

    @property
    def size(self) -> int:
        return len(self.members)


def tiebreak(seed: int, *parts) -> str:
    """A seeded, platform-independent sort key (no Python hash randomisation)."""
    return hashlib.sha256(("|".join(map(str, (seed, *parts)))).encode()).hexdigest()


def assign(groups: list[Group], targets: dict[str, int], seed: int) -> dict[int, str]:
    """Map group id -> split. ``targets`` gives every split's image count; they must sum to the images in groups."""
    splits = [k for k in targets if targets[k] > 0] or list(targets)
    total = sum(targets.values())
    strata_total: Counter = Counter()
    for g in groups:
        strata_total.update(g.strata)
    desired = {k: {s: n * targets[k] / total for s, n in strata_total.items()} for k in splits} if total else {}
    have = {k: Counter() for k in splits}
    filled = dict.fromkeys(splits, 0)
    order = sorted(groups, key=lambda g: (-g.size, tiebreak(seed, g.id)))
    result: dict[int, str] = {}
    for g in order:
        room = [k for k in splits if filled[k] + g.size <= targets[k]]
        if not room:
            # Too big for every split's remaining room: the emptiest takes it (only when few singletons remain).
            room = [max(splits, key=lambda k: (targets[k] - filled[k], -splits.index(k)))]
        weight = sum(g.strata.values())

        def need(k: str) -> tuple:
            rel = sum(n * (desired[k][s] - have[k][s]) / desired[k][s] for s, n in g.strata.items()
                      if desired[k][s] > 0) / weight
            overall = (targets[k] - filled[k]) / targets[k] if targets[k] else 0.0
            return (round(rel, 12), round(overall, 12), tiebreak(seed, g.id, k))

        k = max(room, key=need)
        result[g.id] = k
        filled[k] += g.size
        have[k].update(g.strata)
    return result
