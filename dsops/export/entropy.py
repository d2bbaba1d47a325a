"""Entropy (KL-divergence) calibration: for each activation, the clipping range whose histogram, squeezed into 128
levels, loses the least information (TensorRT's method, with onnxruntime's arithmetic).

onnxruntime's own search (``HistogramCollector.get_entropy_threshold``) loops in Python over every candidate range
and every quantized bin: 0.7-0.9 s a 2048-bin tensor on a 2-core AMD EPYC, about 4 minutes for the 326 tensors
ADG-YOLO calibrates. Here the candidates of one merge width are scored together as one [candidates, bins] array:
0.05-0.1 s a tensor. The arithmetic is onnxruntime's, quirks included (outliers folded into the end bins, q
truncated to integers and zero on the remainder bins, the same smoothing, float32 sums), so the ranges are the ones
it would choose (tests/export/test_entropy.py compares the two).
"""
from __future__ import annotations

import numpy as np

SMOOTHING_EPS = 1e-4  # onnxruntime's smooth_distribution default


def kl_threshold(hist: np.ndarray, edges: np.ndarray, lowest, highest, quantized_bins: int = 128):
    """-> (low, high): the candidate range of least KL divergence, clipped to the tensor's observed [lowest, highest].

    ``hist`` / ``edges`` are a histogram symmetric about zero (as onnxruntime's collector builds it); candidates
    grow outward from the zero bin one bin per side, from ``quantized_bins`` bins wide to the whole histogram.
    """
    hist = np.asarray(hist, dtype=np.int64)
    n, levels = hist.size, quantized_bins
    zero = n // 2
    if zero < levels // 2:
        raise ValueError(f"a histogram of {n} bins is narrower than the {levels} quantized bins")
    half = np.arange(levels // 2, zero + 1)
    start = zero - half
    end = np.minimum(zero + half + 1, n)
    cumulative = np.concatenate([[0], np.cumsum(hist)])
    # candidates of one merge width m (their width // levels) share the layout of their groups: scored together
    merge = (end - start) // levels
    divergence = np.concatenate([_divergences(hist, cumulative, start[merge == m], end[merge == m], levels, int(m))
                                 for m in np.unique(merge)])
    best = int(np.argmin(divergence))
    low, high = edges[start[best]], edges[end[best]]
    return (lowest if low < lowest else low), (highest if high > highest else high)


def _divergences(hist, cumulative, start, end, levels: int, m: int) -> np.ndarray:
    """KL divergence of each candidate range [start, end) of ``hist`` from its ``levels``-level version, for
    candidates whose width // levels is ``m``."""
    n, length = hist.size, end - start
    rows = np.arange(start.size)
    j = np.arange(int(length.max()))[None, :]
    valid = j < length[:, None]
    sliced = np.where(valid, hist[np.minimum(start[:, None] + j, n - 1)], 0)
    p = sliced.copy()
    p[rows, 0] += cumulative[start]
    p[rows, length - 1] += cumulative[n] - cumulative[end]

    # q: `sliced` merged into `levels` groups of m bins (the last group also takes the remainder bins) and spread
    # back over each group's m bins, divided by the number of non-zero bins of p in the group; remainder bins: 0
    grouped = levels * m
    sums = sliced[:, :grouped].reshape(-1, levels, m).sum(axis=2)
    sums[:, -1] += sliced[:, grouped:].sum(axis=1)
    nonzero = (p[:, :grouped] != 0).reshape(-1, levels, m).sum(axis=2)
    spread = np.floor_divide(sums, np.maximum(nonzero, 1)) * (nonzero > 0)  # integer q: ORT stores it as int64
    q = np.zeros_like(p)
    q[:, :grouped] = np.repeat(spread, m, axis=1)

    ps, qs = _smooth(p, valid), _smooth(q, valid)
    divergence = np.full(start.size, np.inf, dtype=np.float32)
    ok = ~(np.isnan(ps).any(axis=1) | np.isnan(qs).any(axis=1))
    if ok.any():
        pn = ps[ok] / ps[ok].sum(axis=1, keepdims=True, dtype=np.float32)
        qn = qs[ok] / qs[ok].sum(axis=1, keepdims=True, dtype=np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(valid[ok], pn * np.log(pn / qn), np.float32(0))
        divergence[ok] = terms.sum(axis=1, dtype=np.float32)
    return divergence


def _smooth(counts: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """onnxruntime's smooth_distribution per row over its valid bins: zeros get eps, the non-zero bins give it back;
    a row without a non-zero bin becomes NaN (onnxruntime scores it infinitely divergent)."""
    zeros = ((counts == 0) & valid).sum(axis=1, keepdims=True)
    nonzeros = valid.sum(axis=1, keepdims=True) - zeros
    eps1 = np.divide(SMOOTHING_EPS * zeros, nonzeros, out=np.zeros(zeros.shape), where=nonzeros > 0)
    is_zero = ((counts == 0) & valid).astype(np.float32)
    is_nonzero = ((counts != 0) & valid).astype(np.float32)
    smoothed = counts.astype(np.float32) + (np.float32(SMOOTHING_EPS) * is_zero
                                            + (-eps1).astype(np.float32) * is_nonzero)
    return np.where(nonzeros > 0, smoothed, np.float32(np.nan))
