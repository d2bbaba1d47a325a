"""Links between images and the groups they make: union-find over links (exact, near, sequence, manifest group).

A link is a pair of sample indices with the reason that ties them. Groups are the connected components: duplicate
clusters (exact + near links, dsops.similarity.duplicates) and the split's groups of images that must land on one
side (dsops.split.groups adds the sequence and manifest-group links). Everything is by sample index into
``manifest.samples``, so results are deterministic for a given manifest order.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Iterable, Sequence

from dsops.core.types import Sample

REASONS = ("exact", "near", "sequence", "group")


@dataclass(frozen=True)
class Link:
    a: int                      # sample index, a < b
    b: int
    reason: str                 # one of REASONS
    distance: int | None = None  # Hamming distance for "near"


class UnionFind:
    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        root = i
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[i] != root:  # path compression keeps later finds O(1)
            self.parent[i], i = root, self.parent[i]
        return root

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            # The smaller index becomes the root, so component ids do not depend on link order.
            self.parent[max(ra, rb)] = min(ra, rb)

    def components(self) -> list[list[int]]:
        comps: dict[int, list[int]] = defaultdict(list)
        for i in range(len(self.parent)):
            comps[self.find(i)].append(i)
        return [comps[r] for r in sorted(comps)]


def star_links(indices: Sequence[int], reason: str) -> Iterable[Link]:
    """Links a star from the first member: enough for union-find, and O(k) instead of O(k^2)."""
    for j in indices[1:]:
        yield Link(indices[0], j, reason)


def exact_links(samples: Sequence[Sample]) -> list[Link]:
    by_hash: dict[str, list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        by_hash[s.sha256].append(i)
    return [link for idx in by_hash.values() if len(idx) > 1 for link in star_links(idx, "exact")]


def build_groups(n: int, links: Iterable[Link]) -> list[list[int]]:
    """Connected components over ``links``, each sorted, listed by smallest member."""
    uf = UnionFind(n)
    for link in links:
        uf.union(link.a, link.b)
    return uf.components()
