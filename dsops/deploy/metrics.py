"""Tracking and ranging quality against known truth: RMS position error, frame-to-frame jitter, id switches (CLEAR-MOT),
mean relative distance error."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def centre(xyxy) -> np.ndarray:
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    return np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2], 1)


@dataclass(frozen=True)
class SeriesError:
    rms_px: float       # RMS of the centre error over frames with an estimate
    jitter_px: float    # RMS of the frame-to-frame change of the error (consecutive frames with estimates)
    frames: int


def series_error(est: list, truth: np.ndarray) -> SeriesError:
    """``est``: per frame an xyxy (4,) estimate or None; ``truth``: (T, 4) true boxes."""
    err = [None if e is None else centre(e)[0] - centre(t)[0] for e, t in zip(est, truth)]
    have = [e for e in err if e is not None]
    if not have:
        return SeriesError(float("nan"), float("nan"), 0)
    rms = float(np.sqrt(np.mean(np.sum(np.square(have), 1))))
    steps = [b - a for a, b in zip(err[:-1], err[1:]) if a is not None and b is not None]
    jit = float(np.sqrt(np.mean(np.sum(np.square(steps), 1)))) if steps else float("nan")
    return SeriesError(rms, jit, len(have))


class TrackMatch:
    """Truth objects matched to tracks frame by frame as CLEAR-MOT does (Bernardin & Stiefelhagen 2008, the
    procedure of py-motmetrics' MOTAccumulator): a truth object keeps the track it was last matched to for as long as
    that track is reported with a box overlapping it by ``iou_min``; the others are paired by optimal assignment.

    Why the carry-over: where two drones cross, their boxes overlap, and a fresh optimal assignment each frame may
    pair each drone with the other's track for a frame and then back, counting two switches per drone where the
    tracker kept both identities. ``assign`` (per frame {truth index: track id}) feeds ``id_switches``."""

    def __init__(self, iou_min: float = 0.3):
        self.iou_min = iou_min
        self.assign: list[dict[int, int]] = []
        self._last: dict[int, int] = {}      # truth index -> the track it was last matched to

    def update(self, truth_xyxy, est_xyxy, track_ids) -> list[tuple[int, int]]:
        """This frame's (truth index, estimate index) pairs; ``track_ids[j]`` is estimate j's track."""
        from dsops.core.geometry import box_iou

        t = np.asarray(truth_xyxy, np.float64).reshape(-1, 4)
        e = np.asarray(est_xyxy, np.float64).reshape(-1, 4)
        kept: dict[int, int] = {}            # truth index -> estimate index, carried over from earlier frames
        if len(t) and len(e):
            iou = box_iou(t, e)
            at = {tid: j for j, tid in enumerate(track_ids)}
            for g in range(len(t)):
                j = at.get(self._last.get(g))
                if j is not None and iou[g, j] >= self.iou_min and j not in kept.values():
                    kept[g] = j
            rest_t = [g for g in range(len(t)) if g not in kept]
            rest_e = [j for j in range(len(e)) if j not in kept.values()]
            kept.update({rest_t[a]: rest_e[b] for a, b in match_truth(t[rest_t], e[rest_e], self.iou_min)})
        pairs = sorted(kept.items())
        frame = {g: track_ids[j] for g, j in pairs}
        self._last.update(frame)
        self.assign.append(frame)
        return pairs

    @property
    def id_switches(self) -> int:
        return id_switches(self.assign)

    @property
    def tracks(self) -> int:
        """Distinct tracks ever matched to a truth object."""
        return len({i for a in self.assign for i in a.values()})


def id_switches(assignments: list[dict[int, int | None]]) -> int:
    """``assignments``: per frame {truth id: track id or None}. A switch is a truth object matched to a track id
    different from the one it was last matched to (CLEAR-MOT's IDSW)."""
    last: dict[int, int] = {}
    switches = 0
    for frame in assignments:
        for gt, tid in frame.items():
            if tid is None:
                continue
            if gt in last and last[gt] != tid:
                switches += 1
            last[gt] = tid
    return switches


def match_truth(truth_xyxy: np.ndarray, est_xyxy: np.ndarray, iou_min: float = 0.3) -> list[tuple[int, int]]:
    """Optimal one-to-one (truth index, estimate index) pairs with IoU >= iou_min."""
    from scipy.optimize import linear_sum_assignment

    from dsops.core.geometry import box_iou

    if not len(truth_xyxy) or not len(est_xyxy):
        return []
    iou = box_iou(np.asarray(truth_xyxy, np.float64), np.asarray(est_xyxy, np.float64))
    r, c = linear_sum_assignment(-iou)
    return [(int(i), int(j)) for i, j in zip(r, c) if iou[i, j] >= iou_min]


def mean_relative_error(real, measured) -> float:
    """mean |d_real - d_mea| / d_real, the paper's ranging metric."""
    real, measured = np.asarray(real, np.float64), np.asarray(measured, np.float64)
    return float(np.mean(np.abs(real - measured) / real))


def range_error_stats(errors: list, edges) -> dict:
    """``errors``: (true distance, relative error) pairs -> their count, mean and P95, over all and per band of
    true distance (``edges``: increasing; each band holds lo <= d < hi, the last one its upper edge too, as in
    numpy.histogram). Bands without a pair are left out."""
    def stats(e):
        e = np.asarray(e, np.float64)
        return {"n": int(len(e)), "mean_rel_error": float(e.mean()) if len(e) else None,
                "p95_rel_error": float(np.percentile(e, 95)) if len(e) else None}

    d = np.array([t for t, _ in errors], np.float64).reshape(-1)
    e = np.array([r for _, r in errors], np.float64).reshape(-1)
    last = len(edges) - 2
    bands = [{"from_m": float(lo), "to_m": float(hi),
              **stats(e[(d >= lo) & ((d < hi) if i < last else (d <= hi))])}
             for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:]))]
    return {**stats(e), "bands": [b for b in bands if b["n"]]}
