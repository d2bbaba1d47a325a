"""Which images must land on the same side of a split: union-find over exact, near, sequence and manifest links.

A link is a pair of sample indices with the reason that ties them. Groups are the connected components. Everything
is by sample index into ``manifest.samples``, so results are deterministic for a given manifest order.
"""
from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import PurePosixPath
from typing import Iterable, Sequence

from dsops.core.errors import UsageError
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


def _chain(indices: Sequence[int], reason: str) -> Iterable[Link]:
    """Links a star from the first member: enough for union-find, and O(k) instead of O(k^2)."""
    for j in indices[1:]:
        yield Link(indices[0], j, reason)


def exact_links(samples: Sequence[Sample]) -> list[Link]:
    by_hash: dict[str, list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        by_hash[s.sha256].append(i)
    return [link for idx in by_hash.values() if len(idx) > 1 for link in _chain(idx, "exact")]


def sequence_key(sample: Sample, pattern: re.Pattern) -> str | None:
    """``clip12_000341.jpg`` -> ``SOURCE:DIR/clip12``: frames of one clip in one folder of one source."""
    p = PurePosixPath(sample.image)
    m = pattern.match(p.stem)
    if not m:
        return None
    return f"{sample.source}:{p.parent}/{m.group('group')}"


def compile_sequence_pattern(pattern: str | None) -> re.Pattern | None:
    if not pattern:
        return None
    try:
        rx = re.compile(pattern)
    except re.error as e:
        raise UsageError(f"sequence_pattern is not a valid regular expression: {e}",
                         fix=r"e.g. ^(?P<group>.+)_(?P<frame>\d{3,})$") from None
    if "group" not in rx.groupindex:
        raise UsageError("sequence_pattern has no (?P<group>...) part naming the clip",
                         fix=r"e.g. ^(?P<group>.+)_(?P<frame>\d{3,})$")
    return rx


def sequence_links(samples: Sequence[Sample], pattern: str | None) -> list[Link]:
    rx = compile_sequence_pattern(pattern)
    if rx is None:
        return []
    by_clip: dict[str, list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        key = sequence_key(s, rx)
        if key is not None:
            by_clip[key].append(i)
    return [link for idx in by_clip.values() if len(idx) > 1 for link in _chain(idx, "sequence")]


def manifest_group_links(samples: Sequence[Sample]) -> list[Link]:
    by_group: dict[str, list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        if s.group:
            by_group[s.group].append(i)
    return [link for idx in by_group.values() if len(idx) > 1 for link in _chain(idx, "group")]


def build_groups(n: int, links: Iterable[Link]) -> list[list[int]]:
    """Connected components over ``links``, each sorted, listed by smallest member."""
    uf = UnionFind(n)
    for link in links:
        uf.union(link.a, link.b)
    return uf.components()
