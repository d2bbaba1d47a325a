"""Multi-target tracking: one BoxEKF per target, per-class optimal assignment, track birth after N hits, death
after M misses, coasting on the prediction through missed frames, stable ids.

Per frame (time t):
  1. every track predicts to t (dt from the previous frame's timestamp);
  2. per class, detections are assigned to tracks by the Hungarian algorithm (scipy linear_sum_assignment) on
     the squared Mahalanobis distance of the innovation (gate: chi-square, 4 dof; a pair outside the gate whose
     boxes still overlap by IoU >= 0.3 is admitted at the gate's cost, so a lagging filter keeps its target) or
     on 1 - IoU (gate: iou_min);
  3. matched tracks update; a tentative track with n_init hits is confirmed and gets the next id;
  4. unmatched tracks coast: a tentative one dies at once, a confirmed one after max_misses consecutive misses;
  5. unmatched detections start tentative tracks.
Only confirmed tracks are reported; a coasting track reports its predicted box with matched = False.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dsops.deploy.ekf import BoxEKF, EKFConfig, xyxy_to_z

CHI2_4DOF = {0.95: 9.488, 0.99: 13.277, 0.999: 18.467}
_BIG = 1e9


@dataclass(frozen=True)
class TrackerConfig:
    ekf: EKFConfig = field(default_factory=EKFConfig)
    match: str = "mahalanobis"   # or "iou"
    gate_chi2: float = CHI2_4DOF[0.999]
    iou_min: float = 0.1
    n_init: int = 3              # hits before a track is confirmed (reported, given an id)
    max_misses: int = 15         # consecutive missed frames a confirmed track coasts before it ends
    min_conf: float = 0.0        # detections below this confidence are ignored

    def __post_init__(self):
        if self.match not in ("mahalanobis", "iou"):
            raise ValueError(f"match must be 'mahalanobis' or 'iou', got {self.match!r}")
        if self.n_init < 1 or self.max_misses < 0:
            raise ValueError("n_init must be >= 1 and max_misses >= 0")

    def to_dict(self) -> dict:
        return {**{k: v for k, v in self.__dict__.items() if k != "ekf"}, "ekf": self.ekf.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "TrackerConfig":
        d = dict(d)
        return cls(ekf=EKFConfig(**d.pop("ekf", {})), **d)


@dataclass
class Track:
    cls: int
    ekf: BoxEKF
    conf: float
    id: int | None = None       # set on confirmation
    hits: int = 1
    misses: int = 0
    age: int = 1
    det_index: int = -1         # this frame's matched detection, -1 when coasting

    @property
    def confirmed(self) -> bool:
        return self.id is not None


@dataclass(frozen=True)
class TrackOutput:
    id: int
    cls: int
    xyxy: np.ndarray            # filtered box (4,), original pixels
    velocity: np.ndarray        # (vx, vy) px/s
    conf: float                 # confidence of the last matched detection
    matched: bool               # False: coasting on the prediction this frame
    det_index: int              # index of the matched detection in this frame's input, -1 when coasting


def _iou_one(a: np.ndarray, b: np.ndarray) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


class Tracker:
    def __init__(self, config: TrackerConfig = TrackerConfig()):
        self.cfg = config
        self.tracks: list[Track] = []
        self.t: float | None = None
        self.next_id = 1

    def _cost(self, tr: Track, z: np.ndarray, box: np.ndarray) -> float:
        iou = _iou_one(tr.ekf.xyxy, box)
        if self.cfg.match == "mahalanobis":
            d2 = tr.ekf.mahalanobis2(z)
            if d2 <= self.cfg.gate_chi2:
                return d2
            # a manoeuvre the filter lags behind: still the same target if the boxes overlap well
            return self.cfg.gate_chi2 if iou >= max(self.cfg.iou_min, 0.3) else _BIG
        return 1.0 - iou if iou >= self.cfg.iou_min else _BIG

    def predicted(self, t: float) -> list[tuple[int, np.ndarray]]:
        """(class, predicted xyxy at time ``t``) of every confirmed track, leaving the filters as they are: where
        to look for targets before this frame's update."""
        dt = 0.0 if self.t is None else max(0.0, t - self.t)
        return [(tr.cls, tr.ekf.predicted_xyxy(dt)) for tr in self.tracks if tr.confirmed]

    def update(self, t: float, xyxy, cls, conf=None) -> list[TrackOutput]:
        """Feed one frame's detections (original pixels) taken at time ``t`` seconds; returns confirmed tracks."""
        from scipy.optimize import linear_sum_assignment

        xyxy = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
        cls = np.asarray(cls, dtype=np.int64).reshape(-1)
        conf = np.ones(len(cls)) if conf is None else np.asarray(conf, dtype=np.float64).reshape(-1)
        keep = np.nonzero((conf >= self.cfg.min_conf) & (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1]))[0]
        dt = 0.0 if self.t is None else max(0.0, t - self.t)
        self.t = t
        for tr in self.tracks:
            if dt > 0:
                tr.ekf.predict(dt)
            tr.age += 1
        zs = {int(i): xyxy_to_z(xyxy[i]) for i in keep}
        matched_det: dict[int, int] = {}   # track index -> det index
        for c in np.unique(np.concatenate([cls[keep], [t_.cls for t_ in self.tracks]]).astype(np.int64)):
            ti = [k for k, tr in enumerate(self.tracks) if tr.cls == c]
            di = [int(i) for i in keep if cls[i] == c]
            if not ti or not di:
                continue
            cost = np.array([[self._cost(self.tracks[k], zs[d], xyxy[d]) for d in di] for k in ti])
            rows, cols = linear_sum_assignment(cost)
            for r, col in zip(rows, cols):
                if cost[r, col] < _BIG:
                    matched_det[ti[r]] = di[col]
        alive, out = [], []
        used = set(matched_det.values())
        for k, tr in enumerate(self.tracks):
            d = matched_det.get(k)
            tr.det_index = -1 if d is None else d
            if d is not None:
                tr.ekf.update(zs[d])
                tr.hits += 1
                tr.misses = 0
                tr.conf = float(conf[d])
                if tr.id is None and tr.hits >= self.cfg.n_init:
                    tr.id, self.next_id = self.next_id, self.next_id + 1
            else:
                tr.misses += 1
                if not tr.confirmed or tr.misses > self.cfg.max_misses:
                    continue  # the track ends
            alive.append(tr)
        for d in keep:
            d = int(d)
            if d in used:
                continue
            tr = Track(int(cls[d]), BoxEKF(zs[d], self.cfg.ekf), float(conf[d]), det_index=d)
            if self.cfg.n_init <= 1:
                tr.id, self.next_id = self.next_id, self.next_id + 1
            alive.append(tr)
        self.tracks = alive
        for tr in self.tracks:
            if tr.confirmed:
                out.append(TrackOutput(tr.id, tr.cls, tr.ekf.xyxy, tr.ekf.x[2:4].copy(), tr.conf, tr.misses == 0,
                                       tr.det_index))
        return out
