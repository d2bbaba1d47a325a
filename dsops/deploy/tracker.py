"""Multi-target tracking: one BoxEKF per target, per-class optimal assignment, track birth after N hits, death
after M misses, coasting on the prediction through missed frames, stable ids.

Per frame (time t):
  1. every track predicts to t (dt from the previous frame's timestamp);
  2. per class, detections are assigned to tracks by the Hungarian algorithm (scipy linear_sum_assignment) on
     the squared Mahalanobis distance of the innovation (gate: chi-square, 4 dof) or on 1 - IoU (gate: iou_min).
     Leaving a track and a detection unpaired costs the gate (half each), so only pairs inside the gate form:
     without that price the algorithm makes as many pairs as it can, and a track that missed its drone grabs a
     second box of the drone beside it (crossing drones);
     then, a second pass: a track still without a detection takes a leftover box that overlaps its own by IoU >=
     0.3 or by ``same_target_overlap`` (intersection over the smaller box): its target after a manoeuvre the filter
     lags or a jump in box size the gate refuses. A leftover box covering a track paired in the first pass is
     that track's second box and stays unpaired, unless it is larger than the paired track's box and covers this
     (confirmed) track as much: the detector's one box over two crossing drones, which may go to this track;
  3. matched tracks update; a tentative track with n_init hits is confirmed and gets the next id. A box that
     overlaps another confirmed track's prediction by ``occlusion_overlap`` updates only its track's centre, with
     ``occluded_noise`` times the usual std where its width is off the prediction by ``occluded_size_change``:
     where drones cross, the detector's box spans both or shows part of the hidden one, so its width would range
     both wrong and its centre lies between them;
  4. unmatched tracks coast: a tentative one dies at once, a confirmed one after max_misses consecutive misses. A
     coasting confirmed track whose predicted box lies ``hidden_cover`` of its area inside the box measured this
     frame for another confirmed track is hidden behind that target (``hidden_by``, its id): the detector sees a
     drone where this one is predicted, and cannot show the one behind;
  5. unmatched detections start tentative tracks, highest confidence first, except on a box that overlaps a live
     track's box (or one born this frame) by ``same_target_overlap``: a detector's second box on one drone (a part
     of it, or a looser copy NMS kept) would otherwise be confirmed after n_init frames as a second track of the
     same target.
Only confirmed tracks are output; a coasting one (``matched`` False, ``misses`` > 0) outputs its predicted box and
the confidence of its last detection: what a caller reports of it is the caller's choice (``dsops detect`` reports
measured tracks and hidden ones, other coasting tracks only when asked, dsops/deploy/detect.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dsops.deploy.ekf import BoxEKF, EKFConfig, xyxy_to_z
from dsops.core.geometry import box_area, box_coverage, box_iou, box_overlap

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
    # a box overlapping a live track's box by this share (intersection over the smaller box) is that track's target:
    # it goes to the track if the track has no detection in the gate this frame, and starts no second track
    same_target_overlap: float = 0.5
    # a matched box overlapping another confirmed track's predicted box by this share (intersection over the smaller
    # box) measures the track's position only: where two drones cross, the detector's box spans both or only the
    # visible part of the hidden one, and its width would range both wrong; the size keeps its prediction
    # (1: only a box wholly inside another track's)
    occlusion_overlap: float = 0.2
    occluded_noise: float = 3.0  # such a box's centre std in multiples of the usual (it lies between the targets),
    # where its width is off the track's predicted width by more than this share: one box over both drones, or the
    # visible part of one; a drone's own box beside the other stays near its prediction and its centre counts fully
    occluded_size_change: float = 0.15
    # a coasting track whose predicted box lies this share of its area inside another confirmed track's box measured
    # this frame is hidden behind that target (TrackOutput.hidden_by): a drone passing behind a nearer one
    hidden_cover: float = 0.5

    def __post_init__(self):
        if self.match not in ("mahalanobis", "iou"):
            raise ValueError(f"match must be 'mahalanobis' or 'iou', got {self.match!r}")
        if self.n_init < 1 or self.max_misses < 0:
            raise ValueError("n_init must be >= 1 and max_misses >= 0")
        if not 0 < self.same_target_overlap <= 1:
            raise ValueError(f"same_target_overlap must be in (0, 1], got {self.same_target_overlap!r}")
        if not 0 < self.occlusion_overlap <= 1:
            raise ValueError(f"occlusion_overlap must be in (0, 1], got {self.occlusion_overlap!r}")
        if not 0 < self.hidden_cover <= 1:
            raise ValueError(f"hidden_cover must be in (0, 1], got {self.hidden_cover!r}")
        if self.occluded_size_change < 0:
            raise ValueError(f"occluded_size_change must be >= 0, got {self.occluded_size_change!r}")
        if self.occluded_noise < 1:
            raise ValueError(f"occluded_noise must be >= 1, got {self.occluded_noise!r}")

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
    size_held: bool = False     # this frame's update used the box's centre only (TrackerConfig.occlusion_overlap)
    hidden_by: int | None = None  # coasting behind this confirmed track's measured box (TrackerConfig.hidden_cover)

    @property
    def confirmed(self) -> bool:
        return self.id is not None


@dataclass(frozen=True)
class TrackOutput:
    id: int
    cls: int
    xyxy: np.ndarray            # filtered box (4,), original pixels
    velocity: np.ndarray        # (vx, vy) px/s
    conf: float                 # confidence of the last matched detection (this frame's when matched)
    matched: bool               # False: coasting on the prediction this frame
    det_index: int              # index of the matched detection in this frame's input, -1 when coasting
    misses: int = 0             # consecutive frames without a detection (0 when matched)
    size_held: bool = False     # matched, but its box overlapped another track's: position measured, size predicted
    hidden_by: int | None = None  # coasting: the id of the track whose measured box covers this one's prediction


def _assign(cost: np.ndarray, miss: float) -> list[tuple[int, int]]:
    """Minimum-cost (row, column) pairs of ``cost`` (rows: tracks, columns: detections) where leaving a row or a
    column unpaired costs ``miss``: the (R + C) x (C + R) matrix [[cost, miss on the diagonal], [miss on the
    diagonal, 0]] (the usual augmentation for assignment with non-assignment costs); pairs costing _BIG never form."""
    from scipy.optimize import linear_sum_assignment

    n, m = cost.shape
    aug = np.full((n + m, m + n), _BIG)
    aug[:n, :m] = cost
    aug[:n, m:][np.diag_indices(n)] = miss
    aug[n:, :m][np.diag_indices(m)] = miss
    aug[n:, m:] = 0.0
    rows, cols = linear_sum_assignment(aug)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if r < n and c < m and cost[r, c] < _BIG]


class Tracker:
    def __init__(self, config: TrackerConfig = TrackerConfig()):
        self.cfg = config
        self.tracks: list[Track] = []
        self.t: float | None = None
        self.next_id = 1

    def _cost(self, tr: Track, z: np.ndarray, box: np.ndarray) -> float:
        if self.cfg.match == "mahalanobis":
            d2 = tr.ekf.mahalanobis2(z)
            return d2 if d2 <= self.cfg.gate_chi2 else _BIG
        iou = float(box_iou(tr.ekf.xyxy[None], box[None])[0, 0])
        return 1.0 - iou if iou >= self.cfg.iou_min else _BIG

    def _second_pass(self, ti: list[int], di: list[int], xyxy: np.ndarray, matched_det: dict[int, int]) -> None:
        """Pair tracks ``ti`` left without a detection with leftover boxes ``di`` that are plainly their target though
        the gate refused them (IoU >= 0.3, or one box mostly inside the other: a manoeuvre the filter lags, a
        detector flipping between tight and loose boxes). No track may be born on such a box, so without this the
        track would coast beside its own target. Adds to ``matched_det`` (track index -> detection index)."""
        from scipy.optimize import linear_sum_assignment

        paired = [self.tracks[k].ekf.xyxy for k in ti if k in matched_det]
        ti = [k for k in ti if k not in matched_det]
        di = [d for d in di if d not in matched_det.values()]
        if not ti or not di:
            return
        a = np.array([self.tracks[k].ekf.xyxy for k in ti])
        ov = box_overlap(a, xyxy[di])
        ok = (box_iou(a, xyxy[di]) >= max(self.cfg.iou_min, 0.3)) | (ov >= self.cfg.same_target_overlap)
        if paired:   # a box covering a paired track is its second box, unless it spans this track too
            paired = np.array(paired)
            cover = box_overlap(xyxy[di], paired)
            covers_paired, j = cover.max(1), cover.argmax(1)
            # larger than the paired track's box (no part of its drone) and over this track as much as over it, this
            # track being a confirmed drone (a tentative one beside a drone is often born on part of it)
            confirmed = np.array([self.tracks[k].confirmed for k in ti])[:, None]
            spans = confirmed & (box_area(xyxy[di]) > box_area(paired[j]))[None, :] & (ov >= covers_paired[None, :])
            ok &= (covers_paired < self.cfg.same_target_overlap)[None, :] | spans
        rows, cols = linear_sum_assignment(-np.where(ok, ov, 0.0))
        for r, col in zip(rows, cols):
            if ok[r, col]:
                matched_det[ti[r]] = di[col]

    def predicted(self, t: float) -> list[tuple[int, np.ndarray]]:
        """(class, predicted xyxy at time ``t``) of every confirmed track, leaving the filters as they are: where
        to look for targets before this frame's update."""
        dt = 0.0 if self.t is None else max(0.0, t - self.t)
        return [(tr.cls, tr.ekf.predicted_xyxy(dt)) for tr in self.tracks if tr.confirmed]

    def update(self, t: float, xyxy, cls, conf=None) -> list[TrackOutput]:
        """Feed one frame's detections (original pixels) taken at time ``t`` seconds; returns confirmed tracks."""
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
            gate = self.cfg.gate_chi2 if self.cfg.match == "mahalanobis" else 1.0 - self.cfg.iou_min
            for r, col in _assign(cost, 0.5 * gate * (1 + 1e-6)):   # a pair at the gate's cost still beats none
                matched_det[ti[r]] = di[col]
            self._second_pass(ti, di, xyxy, matched_det)
        alive, out = [], []
        used = set(matched_det.values())
        predicted = [tr.ekf.xyxy for tr in self.tracks]
        for k, tr in enumerate(self.tracks):
            d = matched_det.get(k)
            tr.det_index = -1 if d is None else d
            tr.size_held = False
            if d is not None:
                tr.size_held = self._overlaps_another(xyxy[d], k, predicted)
                noise = self.cfg.occluded_noise if tr.size_held and self._off_size(zs[d], tr) else 1.0
                tr.ekf.update(zs[d], size=not tr.size_held, noise_scale=noise)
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
        for d in sorted((int(i) for i in keep if int(i) not in used), key=lambda i: -conf[i]):
            if self._covers_live(xyxy[d], int(cls[d]), alive):
                continue  # a second box on a target already tracked
            tr = Track(int(cls[d]), BoxEKF(zs[d], self.cfg.ekf), float(conf[d]), det_index=d)
            if self.cfg.n_init <= 1:
                tr.id, self.next_id = self.next_id, self.next_id + 1
            alive.append(tr)
        self.tracks = alive
        self._mark_hidden(xyxy)
        for tr in self.tracks:
            if tr.confirmed:
                out.append(TrackOutput(tr.id, tr.cls, tr.ekf.xyxy, tr.ekf.x[2:4].copy(), tr.conf, tr.misses == 0,
                                       tr.det_index, tr.misses, tr.size_held, tr.hidden_by))
        return out

    def _mark_hidden(self, xyxy: np.ndarray) -> None:
        """Set ``hidden_by`` on each coasting confirmed track whose prediction lies ``hidden_cover`` inside the box
        measured this frame for another confirmed track (the most covering one; any class)."""
        seen = [(tr.id, xyxy[tr.det_index]) for tr in self.tracks if tr.confirmed and tr.misses == 0]
        for tr in self.tracks:
            tr.hidden_by = None
            if not tr.confirmed or tr.misses == 0 or not seen:
                continue
            cover = box_coverage(tr.ekf.xyxy[None], np.array([b for _, b in seen]))[0]
            j = int(np.argmax(cover))
            if cover[j] >= self.cfg.hidden_cover:
                tr.hidden_by = seen[j][0]

    def _off_size(self, z: np.ndarray, tr: Track) -> bool:
        """Whether the box z = [cx, cy, w, h] is wider or narrower than the track's prediction by more than
        ``occluded_size_change``: it spans two drones or shows part of one (a drone's own box stays close)."""
        return abs(z[2] / max(tr.ekf.x[4], 1e-9) - 1) > self.cfg.occluded_size_change

    def _overlaps_another(self, box: np.ndarray, k: int, predicted: list) -> bool:
        """Whether ``box`` (track k's detection) overlaps the predicted box of another confirmed track (any class)
        by ``occlusion_overlap`` of the smaller box."""
        others = [predicted[j] for j, tr in enumerate(self.tracks) if j != k and tr.confirmed]
        return bool(others) and float(box_overlap(box[None], np.array(others)).max()) >= self.cfg.occlusion_overlap

    def _covers_live(self, box: np.ndarray, c: int, tracks: list[Track]) -> bool:
        """Whether ``box`` overlaps the current box of a track of class ``c`` by ``same_target_overlap`` or more."""
        live = [tr.ekf.xyxy for tr in tracks if tr.cls == c]
        return bool(live) and float(box_overlap(box[None], np.array(live)).max()) >= self.cfg.same_target_overlap
