"""Multi-target tracking on synthetic trajectories and rendered flights' truth: error and jitter below raw
detections, id stability, one track per target."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.deploy.metrics import TrackMatch, centre, id_switches, match_truth, series_error
from dsops.deploy.simulate import (crossing_pass, flight_boxes, noisy, smooth_path, weaving_lanes,
                                   with_second_boxes)
from dsops.deploy.ekf import BoxEKF, EKFConfig, xyxy_to_z
from dsops.deploy.tracker import Tracker, TrackerConfig
from dsops.core.geometry import box_iou, box_overlap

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
    tr, m = Tracker(TrackerConfig(match=match)), TrackMatch()
    for f in range(len(truths[0])):
        boxes = [d[f] for d in dets if d[f] is not None]
        outs = tr.update(f / FPS, boxes, [0] * len(boxes))
        m.update([t[f] for t in truths], [o.xyxy for o in outs], [o.id for o in outs])
    # both matchers carry each target through the crossing on its own id (measured: 0 switches, 2 ids, 98.7 % of
    # target-frames matched, on seeds 4-9); the coverage keeps "no switches" from passing on tracks that never form
    assert sum(len(a) for a in m.assign) >= 0.95 * 2 * len(m.assign)
    assert (m.id_switches, m.tracks) == (0, 2)


def test_overlapping_drones_own_boxes_keep_their_centres_weight():
    # where each drone keeps its own box (near its predicted width) while overlapping another, the box's centre
    # counts fully; weighting it down as for a merged box lets the tracks lag behind their drones there (measured on
    # these 10 runs, 2026-12-18: in the frames where the drones overlap the centre is off by 2.7 % of the box width
    # on average with the default, 3.0 % with occluded_size_change 0, P95 5.2 against 6.1 %; no ID switch either way)
    def overlap_centre_error(cfg):
        err, switches = [], 0
        for seed in range(10):
            rng = np.random.default_rng(seed)   # benchmarks/tracking.py's crossing: own boxes, 4 % noise, 5 % missed
            truths = weaving_lanes(rng)
            dets = [noisy(rng, tb, pos_frac=0.04, size_frac=0.04, drop=0.05) for tb in truths]
            frames = [[d[f] for d in dets if d[f] is not None] for f in range(len(truths[0]))]
            tr, m = Tracker(cfg), TrackMatch()
            for f, boxes in enumerate(frames):
                outs = tr.update(f / FPS, boxes, [0] * len(boxes))
                tb = np.array([t[f] for t in truths])
                others = box_iou(tb, tb) - np.eye(len(tb))
                for g, e in m.update(tb, [o.xyxy for o in outs], [o.id for o in outs]):
                    if others[g].max() > 0:
                        d = centre(outs[e].xyxy)[0] - centre(tb[g])[0]
                        err.append(np.hypot(*d) / (tb[g][2] - tb[g][0]))
            switches += m.id_switches
        return float(np.mean(err)), switches

    default, weighted_down = overlap_centre_error(TrackerConfig()), overlap_centre_error(
        TrackerConfig(occluded_size_change=0.0))
    assert default[1] == weighted_down[1] == 0
    assert default[0] < 0.95 * weighted_down[0]


def test_id_switch_counter():
    assert id_switches([{0: 1, 1: 2}, {0: 1, 1: None}, {0: 2, 1: 2}, {0: 2}]) == 1


def test_track_match_keeps_a_drone_on_its_track_while_the_boxes_overlap():
    # two drones meet: in frame 1 each track's box sits nearer the other drone, yet still overlaps its own (IoU 0.67)
    a0, b0 = [0, 0, 10, 10], [20, 0, 30, 10]
    a1, b1 = [4, 0, 14, 10], [6, 0, 16, 10]
    truth = [[a0, b0], [a1, b1], [a0, b0]]
    kept = [[a0, b0], [b1, a1], [a0, b0]]       # estimates of tracks 1, 2: both tracks keep their drones
    swapped = [[a0, b0], [b1, a1], [b0, a0]]    # ... and in frame 2 the tracks have traded drones
    fresh = [{g: (1, 2)[j] for g, j in match_truth(np.array(t), np.array(e))} for t, e in zip(truth, kept)]
    assert id_switches(fresh) == 4              # a fresh optimal pairing per frame pairs them crosswise in frame 1

    def switches(est):
        m = TrackMatch()
        for t, e in zip(truth, est):
            assert len(m.update(t, e, [1, 2])) == 2
        return m.id_switches, m.tracks

    assert switches(kept) == (0, 2)
    assert switches(swapped) == (2, 2)          # a real trade still counts, once per drone


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_drone_one_track_through_dropouts_and_second_boxes(seed):
    # the clip (dsops synth --sequence axial --d0 3 --d1 30): 356 -> 33 px wide in 2 s; the detector misses
    # 20 % of frames and in 90 % of the others adds a second box on part of the drone, as a loosely trained model
    # does. Measured before the fix: 2-3 tracks, 114-116 outputs for 60 frames (seeds 0-1)
    truth = flight_boxes("axial", 3.0, 30.0)
    rng = np.random.default_rng(seed)
    dets = noisy(rng, truth, pos_frac=0.05, size_frac=0.05, drop=0.2)
    boxes = with_second_boxes(rng, dets, p=0.9)
    assert sum(len(b) == 2 for b in boxes) >= 30
    tr = Tracker(TrackerConfig())
    outs = [tr.update(f / FPS, b, [0] * len(b), np.full(len(b), 0.8)) for f, b in enumerate(boxes)]
    assert {o.id for frame in outs for o in frame} == {1}
    # confirmed on the third of three frames in a row with a detection (n_init = 3), output in every frame after
    first = next(f for f in range(2, len(dets)) if all(d is not None for d in dets[f - 2:f + 1]))
    assert [bool(o) for o in outs] == [f >= first for f in range(len(dets))]
    for f in range(first, len(truth)):
        assert len(outs[f]) == 1
        o = outs[f][0]
        # measured exactly when the detector saw the drone, on the whole box, not the part
        assert o.matched == (dets[f] is not None), f
        if o.matched:
            assert o.det_index == 0 and o.misses == 0
            assert match_truth(truth[f:f + 1], o.xyxy[None]), f    # found: IoU >= 0.3
        else:
            assert o.misses >= 1 and o.det_index == -1


def test_a_size_jump_the_gate_refuses_stays_on_its_track():
    # a detector flipping between a whole-drone box and a box half as wide inside it (IoU 0.25): the Mahalanobis
    # gate and the IoU >= 0.3 rescue refuse the pair, and no track may be born on it (it lies inside the track's box)
    tr = Tracker(TrackerConfig())
    big = np.array([100.0, 100.0, 200.0, 140.0])
    for k in range(5):
        out = tr.update(k / FPS, [big], [0])
    assert [o.id for o in out] == [1]
    small = np.array([125.0, 110.0, 175.0, 130.0])
    for k in range(5, 10):
        out = tr.update(k / FPS, [small], [0])
        assert [(o.id, o.matched) for o in out] == [(1, True)]
    assert len(tr.tracks) == 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rendered_crossing_pass_keeps_two_ids(seed):
    # two drone1 flights rendered on the same image row, one at 8 m left to right, one at 11 m mirrored (right to
    # left): in the middle the far drone's box lies inside the near one's. Misses, jitter and second boxes as above
    truths = crossing_pass(frames=90, near_m=8.0, far_m=11.0)     # (T, 2, 4)
    near, far = truths[:, 0], truths[:, 1]
    assert max(box_overlap(t[:1], t[1:])[0, 0] for t in truths) == pytest.approx(1.0)
    rng = np.random.default_rng(seed)
    dets = [with_second_boxes(rng, noisy(rng, t, pos_frac=0.04, size_frac=0.04, drop=0.1), p=0.3) for t in (near, far)]
    tr, m = Tracker(TrackerConfig()), TrackMatch()
    for f in range(len(truths)):
        boxes = np.concatenate([dets[0][f], dets[1][f]])
        outs = [o for o in tr.update(f / FPS, boxes, [0] * len(boxes)) if o.matched]
        m.update(truths[f], [o.xyxy for o in outs], [o.id for o in outs])
        assert len(outs) <= 2, f
    assign = m.assign
    assert m.id_switches == 0
    assert {i for a in assign for i in a.values()} == {1, 2}
    seen = sum(len(boxes) > 0 for d in dets for boxes in d)
    assert sum(len(a) for a in assign) >= 0.95 * seen - 6   # every measured drone found (less n_init frames)


def _merged_crossing(seed: int = 0):
    """The crossing pass with one box over both drones while they overlap (> 0.2 of the smaller box), each drone's
    own box with 3 % noise elsewhere: truths (T, 2, 4), per-frame boxes, per-frame merged flags."""
    truths = crossing_pass(frames=90, near_m=8.0, far_m=11.0)
    rng = np.random.default_rng(seed)
    merged = [box_overlap(t[:1], t[1:])[0, 0] > 0.2 for t in truths]
    frames = [np.array([[*np.minimum(t[0, :2], t[1, :2]), *np.maximum(t[0, 2:], t[1, 2:])]]) if m
              else np.array([noisy(rng, [b], pos_frac=0.03, size_frac=0.03, drop=0.0)[0] for b in t])
              for t, m in zip(truths, merged)]
    return truths, frames, merged


def test_a_merged_box_where_drones_cross_moves_the_track_but_keeps_its_size():
    # the crossing pass as a quickstart-sized detector sees it: while the boxes overlap, one box spanning both
    # drones (the far one is not found); elsewhere each drone's own box with 3 % noise
    truths, frames, merged = _merged_crossing()

    def run(cfg):
        tr, err, held, ids = Tracker(cfg), [], [], set()
        for f, (boxes, t, m) in enumerate(zip(frames, truths, merged)):
            outs = [o for o in tr.update(f / FPS, boxes, [0] * len(boxes)) if o.matched]
            ids |= {o.id for o in outs}
            if m:
                o, = outs      # the merged box updates one track; the other coasts (not measured)
                g = 0 if o.id == 1 else 1      # id 1 was born on the near drone (ids are checked below)
                err.append(abs((o.xyxy[2] - o.xyxy[0]) / (t[g, 2] - t[g, 0]) - 1))
                held.append(o.size_held)
        return float(np.mean(err)), held, ids

    held_err, held, ids = run(TrackerConfig())
    taken_err, taken, _ = run(TrackerConfig(occlusion_overlap=1.0))
    assert sum(merged) >= 12 and all(held) and not any(taken)
    # measured 2026-12-17: width 2.1 % off with the size held, 32 % when the merged box's width is taken
    assert held_err < 0.05 and taken_err > 0.15, (held_err, taken_err)
    # the merged box's centre, weighted down (occluded_noise), does not drag either track off its drone: both
    # come out of the crossing on their own ids
    assert ids == {1, 2}


def test_a_drone_behind_a_merged_box_is_hidden_by_the_track_that_took_it():
    truths, frames, merged = _merged_crossing()
    tr = Tracker(TrackerConfig())
    hidden_frames = 0
    for f, (boxes, t, m) in enumerate(zip(frames, truths, merged)):
        outs = tr.update(f / FPS, boxes, [0] * len(boxes))
        seen = {o.id for o in outs if o.matched}
        hidden = [o for o in outs if o.hidden_by is not None]
        assert all(not o.matched and o.hidden_by in seen for o in hidden), f
        if not m:
            assert not hidden, f          # each drone has its own box: nothing is hidden
            continue
        o, = hidden                       # the merged box went to one track; the other lies behind it
        g = 0 if o.id == 1 else 1
        # its predicted box still covers its drone (what `dsops detect` then reports, marked hidden)
        assert match_truth(t[g:g + 1], o.xyxy[None]) == [(0, 0)], f
        hidden_frames += 1
    assert hidden_frames == sum(merged) >= 12


def test_a_coasting_track_is_hidden_only_inside_another_tracks_measured_box():
    tr = Tracker(TrackerConfig(n_init=1, hidden_cover=0.5))
    a, b = np.array([340.0, 90, 440, 150]), np.array([420.0, 100, 470, 130])   # two classes; b overlaps a's edge
    tr.update(0.0, [a, b], [0, 1])
    # b's drone is not seen; 40 % of its prediction lies inside a's box: it coasts, hidden by nothing
    outs = {o.id: o for o in tr.update(0.1, [a], [0])}
    assert outs[1].matched and not outs[2].matched and outs[2].hidden_by is None
    # a's box moves over all of b's prediction: b is behind track 1 (a drone of any class hides it)
    outs = {o.id: o for o in tr.update(0.2, [a + [30, 0, 30, 0]], [0])}
    assert outs[1].matched and outs[2].hidden_by == 1
    # nothing measured: both coast, neither hidden
    outs = tr.update(0.3, [], [])
    assert len(outs) == 2 and all(not o.matched and o.hidden_by is None for o in outs)


def test_a_box_over_two_crossing_drones_goes_to_the_track_that_found_no_box_of_its_own():
    # frame 36 of the quickstart's crossing: the far drone's own box pairs with its track, and the detector's second
    # box spans both drones; the near track (no box of its own) takes that box, its size held, and is measured
    tr = Tracker(TrackerConfig(n_init=1))
    near, far = np.array([150.0, 170, 260, 230]), np.array([400.0, 180, 480, 224])
    for k in range(10):   # near moves right, far left, 6 px a frame
        step = np.array([6.0, 0, 6, 0]) * k
        tr.update(k / FPS, [near + step, far - step], [0, 0])
    step = np.array([6.0, 0, 6, 0]) * 10
    own_far, merged = far - step, np.array([near[0] + 60, 168, far[2] - 60, 232])
    outs = {o.id: o for o in tr.update(10 / FPS, [own_far, merged], [0, 0])}
    assert outs[1].matched and outs[1].det_index == 1 and outs[1].size_held
    assert outs[2].matched and outs[2].det_index == 0
    # a looser second box of the far drone reaching only partly over the near one's prediction stays unpaired
    tr2 = Tracker(TrackerConfig(n_init=1))
    for k in range(10):
        step = np.array([6.0, 0, 6, 0]) * k
        tr2.update(k / FPS, [near + step, far - step], [0, 0])
    loose = np.array([own_far[0] - 80, 176, own_far[2] + 4, 228])   # covers far wholly, 70 % of near's prediction
    outs = {o.id: o for o in tr2.update(10 / FPS, [own_far, loose], [0, 0])}
    assert not outs[1].matched and outs[2].det_index == 0
    # a tentative track beside a drone (born on a part box at its edge, as on the 3 m frames of the axial clip)
    # takes no box spanning that drone: it is no second drone yet, and would be confirmed on the drone's boxes
    tr3 = Tracker(TrackerConfig())
    drone = np.array([200.0, 200, 360, 270])
    for k in range(3):
        tr3.update(k / FPS, [drone], [0])
    tr3.update(3 / FPS, [drone, [362.0, 210, 440, 240]], [0, 0])   # a part box just off the drone's right edge
    outs = tr3.update(4 / FPS, [drone, [230.0, 202, 430, 272]], [0, 0])   # the drone's own box and a looser one
    assert [o.id for o in outs] == [1] and len(tr3.tracks) == 1       # the tentative track found nothing: it ends


@pytest.mark.parametrize("size_velocity", [False, True])
def test_a_centre_only_update_leaves_the_size_to_the_prediction(size_velocity):
    f = BoxEKF(xyxy_to_z([100, 100, 160, 130]), EKFConfig(size_velocity=size_velocity))
    f.predict(1 / 30)
    before = f.x.copy()
    f.update(xyxy_to_z([110, 104, 250, 140]), size=False)    # a box twice as wide, shifted 40 px
    assert f.x[4] == pytest.approx(before[4]) and f.x[5] == pytest.approx(before[5])
    assert f.x[0] > before[0] + 5                              # the centre moved towards the measurement
    f.update(xyxy_to_z([110, 104, 250, 140]))
    assert f.x[4] > before[4] + 5                              # a full update takes the width
