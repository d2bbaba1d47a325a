"""Multi-target tracking on synthetic trajectories: error and jitter below raw detections, id stability."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.deploy.metrics import id_switches, match_truth, series_error
from dsops.deploy.simulate import noisy, smooth_path
from dsops.deploy.tracker import Tracker, TrackerConfig

FPS = 30.0


def _run_single(truth, dets, cfg=TrackerConfig()):
    tr = Tracker(cfg)
    est = []
    for f, d in enumerate(dets):
        outs = tr.update(f / FPS, [] if d is None else [d], [] if d is None else [0])
        est.append(max(outs, key=lambda o: (o.matched, -o.id)).xyxy if outs else None)
    return est


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filter_beats_raw_detections_by_30_percent(seed):
    rng = np.random.default_rng(seed)
    truth = smooth_path(rng, 300, FPS)
    dets = noisy(rng, truth, pos_frac=0.05, size_frac=0.05, drop=0.15)
    est = _run_single(truth, dets)
    # compare on the frames that have a raw detection (coasting frames are scored separately below)
    est_on_det = [e if d is not None else None for e, d in zip(est, dets)]
    raw, filt = series_error(dets, truth), series_error(est_on_det, truth)
    assert filt.rms_px <= 0.7 * raw.rms_px, (filt, raw)
    assert filt.jitter_px <= 0.7 * raw.jitter_px, (filt, raw)
    # through missed frames the track coasts on the prediction and stays close
    coast = series_error([e if d is None else None for e, d in zip(est, dets)], truth)
    assert coast.frames > 20 and coast.rms_px < 2 * raw.rms_px


def test_birth_after_n_hits_death_after_m_misses_and_coasting():
    cfg = TrackerConfig(n_init=3, max_misses=4)
    tr = Tracker(cfg)
    box = np.array([100.0, 100.0, 140.0, 120.0])
    assert tr.update(0.0, [box], [1]) == []
    assert tr.update(0.1, [box + 1], [1]) == []
    out = tr.update(0.2, [box + 2], [1])
    assert [o.id for o in out] == [1] and out[0].matched and out[0].cls == 1
    for k in range(4):  # coasting: still reported, unmatched
        out = tr.update(0.3 + 0.1 * k, [], [])
        assert len(out) == 1 and not out[0].matched and out[0].det_index == -1
    assert tr.update(0.7, [], []) == []  # fifth miss: the track ends
    assert tr.tracks == []
    # a new target gets a new id
    for k in range(3):
        out = tr.update(1.0 + 0.1 * k, [box], [1])
    assert [o.id for o in out] == [2]


def test_classes_are_tracked_separately():
    tr = Tracker(TrackerConfig(n_init=1))
    box = np.array([100.0, 100.0, 140.0, 120.0])
    out = tr.update(0.0, [box, box + 0.5], [0, 2])
    assert sorted(o.cls for o in out) == [0, 2] and len({o.id for o in out}) == 2
    out = tr.update(0.033, [box + 0.5], [2])
    assert {o.cls: o.matched for o in out} == {0: False, 2: True}


def _crossing(rng, frames=150):
    t = np.arange(frames) / FPS
    a = np.stack([100 + 80 * t, 200 + 0 * t], 1)          # left to right
    b = np.stack([500 - 80 * t, 210 + 0 * t], 1)          # right to left, crossing at t = 2.5 s
    out = []
    for c in (a, b):
        w, h = 40.0, 18.0
        out.append(np.concatenate([c - [w / 2, h / 2], c + [w / 2, h / 2]], 1))
    return out


@pytest.mark.parametrize("match", ["mahalanobis", "iou"])
def test_crossing_targets_keep_their_ids(match):
    rng = np.random.default_rng(4)
    truths = _crossing(rng)
    dets = [noisy(rng, t, pos_frac=0.03, size_frac=0.03, drop=0.05) for t in truths]
    tr = Tracker(TrackerConfig(match=match))
    assign = []
    for f in range(len(truths[0])):
        boxes = [d[f] for d in dets if d[f] is not None]
        outs = tr.update(f / FPS, boxes, [0] * len(boxes))
        tb = np.array([t[f] for t in truths])
        pairs = match_truth(tb, np.array([o.xyxy for o in outs]).reshape(-1, 4))
        assign.append({g: outs[e].id for g, e in pairs})
    # both matchers carry each target through the crossing on its own id (measured: 0 switches, 2 ids, 98.7 % of
    # target-frames matched, on seeds 4-9); the coverage keeps "no switches" from passing on tracks that never form
    assert sum(len(a) for a in assign) >= 0.95 * 2 * len(assign)
    assert id_switches(assign) == 0
    assert len({i for a in assign for i in a.values()}) == 2


def test_id_switch_counter():
    assert id_switches([{0: 1, 1: 2}, {0: 1, 1: None}, {0: 2, 1: 2}, {0: 2}]) == 1
