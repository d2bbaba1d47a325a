"""Find every pair of 64-bit hashes within a Hamming radius without an all-pairs loop: multi-index hashing.

Norouzi et al., "Fast Search in Hamming Space with Multi-Index Hashing" (CVPR 2012): cut the 64 bits into m
chunks; if two codes differ in at most r bits, some chunk differs in at most floor(r / m) bits (pigeonhole). So each
query probes, per chunk, every chunk value within that small radius of its own, looked up by binary search in the
sorted chunk column; the few candidates that share a chunk are checked on all 64 bits. All of it is numpy.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

BITS = 64
MAX_WIDTH = 22


def _chunks(m: int) -> list[tuple[int, int]]:
    """(shift, width) of m near-equal chunks covering 64 bits, widest first."""
    widths = [BITS // m + (1 if k < BITS % m else 0) for k in range(m)]
    out, shift = [], BITS
    for w in widths:
        shift -= w
        out.append((shift, w))
    return out


def _plan(radius: int, n_entries: int) -> tuple[int, int]:
    """Chunks m and per-chunk radius r = floor(radius / m) with the least expected work per query.

    Work per query ~ probes * (1 + candidates per probe), candidates per probe = n_entries / 2^width: a probe and a
    candidate cost about the same (~0.1 us each, measured at 30k x 11 codes, radius 10: (4, 2) 10 s, (3, 3) 19 s).
    Chunks are at most 22 bits wide (a 4M-entry bucket table).
    """
    best = None
    for m in range(3, 17):
        r = radius // m
        width = -(-BITS // m)
        if width > MAX_WIDTH:
            continue
        probes = m * sum(_n_choose_k(width, k) for k in range(r + 1))
        cost = probes * (1 + n_entries / 2.0 ** width)
        if best is None or cost < best[0]:
            best = (cost, m, r)
    return best[1], best[2]


def _n_choose_k(n: int, k: int) -> int:
    from math import comb

    return comb(n, k)


def _flip_masks(width: int, r: int) -> np.ndarray:
    masks = [0]
    for k in range(1, r + 1):
        for bits in combinations(range(width), k):
            masks.append(sum(1 << b for b in bits))
    return np.array(masks, dtype=np.uint64)


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.bitwise_count(np.bitwise_xor(a, b)).astype(np.int64)


def radius_pairs(queries: np.ndarray, entries: np.ndarray, radius: int,
                 batch: int = 2_000_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All (q, e, distance) with hamming(queries[q], entries[e]) <= radius, sorted by (q, e), each pair once.

    queries, entries: 1-D uint64 arrays.
    """
    queries = np.ascontiguousarray(queries, dtype=np.uint64)
    entries = np.ascontiguousarray(entries, dtype=np.uint64)
    if radius < 0 or len(queries) == 0 or len(entries) == 0:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty, empty
    m, r = _plan(radius, len(entries))
    found_q, found_e = [], []
    for shift, width in _chunks(m):
        mask = np.uint64((1 << width) - 1)
        ekey = ((entries >> np.uint64(shift)) & mask).astype(np.int64)
        order = np.argsort(ekey, kind="stable")
        bucket_n = np.bincount(ekey, minlength=1 << width)   # bucket table: O(1) lookups, no binary search
        bucket_lo = np.cumsum(bucket_n) - bucket_n
        qkey = ((queries >> np.uint64(shift)) & mask).astype(np.int64)
        for flip in _flip_masks(width, r):
            probe = qkey ^ int(flip)
            counts = bucket_n[probe]
            nz = np.flatnonzero(counts)
            if len(nz) == 0:
                continue
            lo = bucket_lo[probe]
            # Expand the buckets into candidate pairs, in batches to bound memory.
            cum = np.cumsum(counts[nz])
            start = 0
            while start < len(nz):
                base = int(cum[start - 1]) if start else 0
                stop = max(int(np.searchsorted(cum, base + batch, side="right")), start + 1)
                sel = nz[start:stop]
                c = counts[sel]
                q = np.repeat(sel, c)
                offs = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
                e = order[np.repeat(lo[sel], c) + offs]
                keep = hamming(queries[q], entries[e]) <= radius
                found_q.append(q[keep])
                found_e.append(e[keep])
                start = stop
    if not found_q:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty, empty
    q = np.concatenate(found_q).astype(np.int64)
    e = np.concatenate(found_e).astype(np.int64)
    # A pair close in several chunks is found several times.
    key = np.unique(q * len(entries) + e)
    q, e = key // len(entries), key % len(entries)
    return q, e, hamming(queries[q], entries[e])
