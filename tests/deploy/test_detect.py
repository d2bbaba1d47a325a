"""The detect loop end to end: sources, tracking + ranging on rendered sequences, JSONL/CSV output, the CLI."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dsops.optics.camera import PROFILES
from dsops.deploy.detect import (DetectConfig, RecordWriter, RunCounts, annotate, detect_stream, open_source,
                                 read_records)
from dsops.deploy.metrics import mean_relative_error
from dsops.inference import Backend
from dsops.deploy.simulate import with_second_boxes
from dsops.inference import Detections
from dsops.synth import SequenceConfig, SynthConfig, read_truth, render_dataset

CAM = PROFILES["synth"].with_size(480, 270)  # 12 mm on a 2.9 um sensor, cropped: f/s = 4138 px
NAMES = ["drone1", "drone2", "drone3", "drone"]


class OracleBackend(Backend):
    """A test double standing in for a network: the rendered truth boxes plus detector-like noise, keyed by the
    frame size + frame order, so the tracking/ranging/output path is tested without a trained model. ``second``:
    the chance of a second box on part of the drone (dsops.deploy.simulate.with_second_boxes); ``sent``: per frame
    the number of drones it reported."""
    kind = "oracle"

    def __init__(self, truth, noise=0.03, drop=0.1, seed=0, second=0.0):
        self.names, self.imgsz = NAMES, (320, 320)
        self.boxes = [[(o["cls_id"], o["xyxy"]) for o in r["objects"]] for r in truth["images"]]
        self.rng, self.noise, self.drop, self.i = np.random.default_rng(seed), noise, drop, 0
        self.second, self.sent = second, []

    def detect(self, rgb, conf=0.25, iou=0.7, max_det=300):
        objs = self.boxes[self.i]
        self.i += 1
        keep = [(c, b) for c, b in objs if self.rng.random() >= self.drop]
        self.sent.append(len(keep))
        if not keep:
            return Detections.empty()
        xyxy = []
        for _, (x1, y1, x2, y2) in keep:
            w = x2 - x1
            cx = (x1 + x2) / 2 + self.rng.normal(0, self.noise * w)
            cy = (y1 + y2) / 2 + self.rng.normal(0, self.noise * w)
            nw, nh = w * (1 + self.rng.normal(0, self.noise)), (y2 - y1) * (1 + self.rng.normal(0, self.noise))
            xyxy.append([cx - nw / 2, cy - nh / 2, cx + nw / 2, cy + nh / 2])
        cls = [c for c, _ in keep]
        if self.second:  # each box, then maybe a second box on part of it
            groups = with_second_boxes(self.rng, list(np.array(xyxy)), self.second)
            cls = [c for c, g in zip(cls, groups) for _ in g]
            xyxy = [b for g in groups for b in g]
        return Detections(np.array(xyxy, np.float32), np.full(len(xyxy), 0.9, np.float32), np.array(cls, np.int64))


@pytest.fixture(scope="module")
def axial_clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("axial")
    seq = SequenceConfig(clips=1, frames=90, fps=30.0, trajectory="axial", d0=12.0, d1=40.0, cls="drone1")
    cfg = SynthConfig(camera=CAM, classes=tuple(NAMES), pose="fixed", elevation_deg=(10, 10), sequence=seq,
                      seed=7, formats=("yolo",))
    render_dataset(out, cfg, progress=False)
    return out


def test_tracked_ranging_beats_raw_boxes(axial_clip):
    truth = read_truth(axial_clip)
    real = np.array([r["objects"][0]["distance_m"] for r in truth["images"]])
    results = {}
    from dsops.deploy.ekf import EKFConfig
    from dsops.deploy.tracker import TrackerConfig

    # the paper's EKF (random-walk size) and the size-velocity extension
    variants = {"raw": None, "paper": EKFConfig(), "size_velocity": EKFConfig(size_velocity=True)}
    for track, ekf in variants.items():
        src = open_source(axial_clip / "images", fps=30.0)
        cfg = DetectConfig(track=ekf is not None, camera=CAM, tracker=TrackerConfig(ekf=ekf or EKFConfig()))
        recs = list(detect_stream(src.frames, OracleBackend(truth, seed=1), cfg))
        assert [r.time_s for r in recs] == pytest.approx([i / 30 for i in range(90)])
        pairs = [(real[r.frame], r.objects[0].distance_m) for r in recs if r.objects and r.objects[0].matched]
        results[track] = mean_relative_error(*zip(*pairs))
        if ekf is not None:
            assert {o.track_id for r in recs for o in r.objects} == {1}
    assert results["raw"] < 0.06              # 3 % box noise -> a few % distance noise
    # the paper's random-walk size lags this 9 m/s recession a little; the size velocity removes the lag
    assert results["paper"] < results["raw"]
    assert results["size_velocity"] < 0.7 * results["raw"]


def test_measured_objects_only_unless_coasting_is_asked_for(axial_clip, tmp_path):
    # a detector that misses 20 % of frames and adds a part-of-the-drone box to 90 % of the others
    truth = read_truth(axial_clip)
    runs = {}
    for coast in (False, True):
        backend = OracleBackend(truth, drop=0.2, seed=3, second=0.9)
        src = open_source(axial_clip / "images", fps=30.0)
        runs[coast] = list(detect_stream(src.frames, backend, DetectConfig(camera=CAM, report_coasting=coast)))
    seen = [n > 0 for n in backend.sent]
    assert sum(seen) < 80
    first = next(f for f in range(2, 90) if all(seen[f - 2:f + 1]))   # confirmed on the 3rd hit in a row
    measured = [seen[f] and f >= first for f in range(90)]
    coasting = [not seen[f] and f >= first for f in range(90)]           # no gap here is longer than max_misses
    n_meas, n_coast = sum(measured), sum(coasting)
    assert n_coast >= 5

    # default: exactly one object in each frame the drone was detected (no second track), measured, none otherwise
    recs = runs[False]
    assert [len(r.objects) for r in recs] == [int(m) for m in measured]
    assert [r.coasting for r in recs] == [int(c) for c in coasting]
    objs = [o for r in recs for o in r.objects]
    assert {o.track_id for o in objs} == {1}
    assert all(o.matched and o.coast_frames == 0 and o.conf == pytest.approx(0.9) and o.last_conf is None
               and o.distance_m > 0 and o.distance_note is None for o in objs)
    counts = RunCounts()
    for r in recs:
        counts.add(r)
    assert counts.to_dict() == {"frames": 90, "objects": n_meas, "measured": n_meas, "with_distance": n_meas,
                                "coasting": n_coast, "coasting_reported": 0, "hidden_reported": 0, "tracks": 1}
    assert counts.line() == (f"90 frames: {n_meas} measured objects ({n_meas} with a distance), {n_coast} coasting "
                             "predictions (not reported; --coast reports them), 1 track")

    # --coast: the same measured objects, and the coasting tracks marked, their confidence kept apart
    recs_c = runs[True]
    assert [[o for o in r.objects if o.matched] for r in recs_c] == [list(r.objects) for r in recs]
    coast = [(r.frame, o) for r in recs_c for o in r.objects if not o.matched]
    assert [f for f, _ in coast] == [f for f in range(90) if coasting[f]]
    for f, o in coast:
        run = next(k for k in range(1, f + 1) if seen[f - k])           # frames since the last detection
        assert (o.conf, o.last_conf, o.coast_frames, o.track_id) == (None, pytest.approx(0.9), run, 1)
        assert o.distance_m > 0 and o.distance_note.startswith("predicted")
    counts = RunCounts()
    for r in recs_c:
        counts.add(r)
    f = coast[0][0]   # drawn: a thin box labelled with its coasting frames and a predicted (~) distance
    assert annotate(np.zeros((270, 480, 3), np.uint8), recs_c[f]).shape == (270, 480, 3)
    assert (counts.measured, counts.coasting, counts.coasting_reported) == (n_meas, n_coast, n_coast)
    assert counts.line().endswith(f"{n_coast} coasting predictions (reported, matched: false), 1 track")

    # written and read back: the schema holds coasting objects to conf null, measured ones to coast_frames 0
    for fmt in ("jsonl", "csv"):
        w = RecordWriter(tmp_path / f"c.{fmt}")
        for r in recs_c:
            w.write(r)
        w.close()
    rows = list(csv.DictReader(open(tmp_path / "c.csv")))
    assert len(rows) == n_meas + n_coast
    assert {(r["matched"], r["conf"], r["last_conf"]) for r in rows if r["coast_frames"] != "0"} == {("0", "", "0.9")}
    docs = read_records(tmp_path / "c.jsonl")
    assert sum(d["coasting"] for d in docs) == n_coast
    bad = next(d for d in docs if any(not o["matched"] for o in d["objects"]))
    from dsops.core.errors import UsageError
    from dsops.core.schema import validate

    for o in bad["objects"]:
        o["conf"] = 0.9   # a frozen confidence presented as a measurement
    with pytest.raises(UsageError):
        validate(bad, "detections")


class ReplayBackend(Backend):
    """Replays given boxes (class 0, confidence 0.8), one list per frame, whatever the pixels."""
    kind = "replay"

    def __init__(self, frames):
        self.names, self.imgsz, self.frames, self.i = NAMES, (320, 320), frames, 0

    def detect(self, rgb, conf=0.25, iou=0.7, max_det=300):
        boxes = np.asarray(self.frames[self.i], np.float32).reshape(-1, 4)
        self.i += 1
        return Detections(boxes, np.full(len(boxes), 0.8, np.float32), np.zeros(len(boxes), np.int64))


def test_a_drone_hidden_behind_a_nearer_one_is_reported_marked_unless_asked_not_to(tmp_path):
    from dsops.deploy.detect import Frame
    from dsops.deploy.simulate import crossing_pass
    from dsops.optics.camera import get_camera

    # the crossing pass where the detector draws one box over both drones while they overlap
    truths = crossing_pass(frames=90, near_m=8.0, far_m=11.0)
    merged = [float(np.prod(np.clip(np.minimum(t[0, 2:], t[1, 2:]) - np.maximum(t[0, :2], t[1, :2]), 0, None)))
              > 0.2 * float(np.prod(t[1, 2:] - t[1, :2])) for t in truths]
    boxes = [[[*np.minimum(t[0, :2], t[1, :2]), *np.maximum(t[0, 2:], t[1, 2:])]] if m else list(t)
             for t, m in zip(truths, merged)]
    blank = np.zeros((480, 640, 3), np.uint8)
    cam = get_camera("synth-vga")
    runs = {}
    for hidden in (True, False):
        frames = (Frame(i, i / 30.0, f"f{i}", blank) for i in range(len(truths)))
        runs[hidden] = list(detect_stream(frames, ReplayBackend(boxes),
                                          DetectConfig(camera=cam, report_hidden=hidden)))
    recs = runs[True]
    shown = [[o for o in r.objects if o.hidden_by is not None] for r in recs]
    n_merged = sum(merged)
    assert n_merged >= 12
    for r, h, m in zip(recs, shown, merged):
        assert len(h) == int(m), r.frame            # the drone behind the merged box, in each merged frame only
        for o in h:
            measured = next(x for x in r.objects if x.matched)
            assert (o.matched, o.conf, o.last_conf, o.hidden_by) == (False, None, pytest.approx(0.8), measured.track_id)
            assert o.coast_frames >= 1 and o.distance_note.endswith(f"hidden behind track {measured.track_id}")
    # the far drone (11 m) is ranged from its held width while hidden: within 5 % of the truth
    far = [o.distance_m for h in shown for o in h]
    assert np.mean(np.abs(np.array(far) / 11.0 - 1)) < 0.05
    # --no-hidden: the same measured objects, nothing coasting reported
    assert [[o for o in r.objects if o.matched] for r in recs] == [list(r.objects) for r in runs[False]]
    counts = RunCounts()
    for r in recs:
        counts.add(r)
    assert counts.hidden_reported == counts.coasting_reported == n_merged
    assert counts.coasting >= n_merged
    rest = counts.coasting - n_merged
    assert (f"{counts.coasting} coasting predictions ({n_merged} hidden behind another target, reported"
            + (f"; the other {rest} not (--coast reports them))" if rest else ")")) in counts.line()
    w = RecordWriter(tmp_path / "h.jsonl")
    for r in recs:
        w.write(r)
    w.close()
    docs = read_records(tmp_path / "h.jsonl")   # the schema takes hidden_by on coasting objects
    assert sum(o["hidden_by"] is not None for d in docs for o in d["objects"]) == n_merged
    assert annotate(blank, recs[[i for i, m in enumerate(merged) if m][0]]).shape == (480, 640, 3)


def test_jsonl_and_csv_outputs(axial_clip, tmp_path):
    truth = read_truth(axial_clip)
    src = open_source(axial_clip / "images")
    recs = list(detect_stream(src.frames, OracleBackend(truth, drop=0.0), DetectConfig(camera=CAM, track=False)))
    for fmt in ("jsonl", "csv"):
        w = RecordWriter(tmp_path / f"d.{fmt}")
        for r in recs:
            w.write(r)
        w.close()
    docs = read_records(tmp_path / "d.jsonl")  # validates against schemas/detections.schema.json
    assert len(docs) == 90 and docs[0]["objects"][0]["name"] == "drone1"
    assert docs[0]["objects"][0]["distance_m"] == pytest.approx(12.0, rel=0.15)
    rows = list(csv.DictReader(open(tmp_path / "d.csv")))
    assert len(rows) == 90 and rows[0]["track_id"] == "" and float(rows[5]["distance_m"]) > 0


def test_video_source_times_and_unknown_width_note(axial_clip, tmp_path):
    import cv2

    frames = sorted((axial_clip / "images").iterdir())[:20]
    path = tmp_path / "clip.mp4"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (480, 270))
    for f in frames:
        vw.write(cv2.imread(str(f)))
    vw.release()
    src = open_source(path)
    got = list(src.frames)
    src.close()
    assert src.kind == "video" and len(got) == 20 and src.fps == pytest.approx(25.0)
    assert [f.time_s for f in got] == pytest.approx([i / 25 for i in range(20)], abs=1e-3)

    class Generic(Backend):
        names, imgsz = NAMES, (320, 320)

        def detect(self, rgb, **kw):
            return Detections(np.array([[10, 10, 50, 30]], np.float32), np.array([0.8], np.float32),
                              np.array([3], np.int64))
    rec = next(detect_stream(iter(got), Generic(), DetectConfig(camera=CAM, track=False)))
    assert rec.objects[0].distance_m is None and "no known physical width" in rec.objects[0].distance_note


@pytest.fixture(scope="module")
def tiny_onnx(tmp_path_factory):
    """An (untrained) ADG-YOLO exported at 128 px: the real ONNX backend and post-processing path."""
    from dsops.models import build_model, export_onnx

    path = tmp_path_factory.mktemp("onnx") / "adg128.onnx"
    export_onnx(build_model("adg-yolo", nc=4).eval(), path, imgsz=128, head="decoded", names=NAMES)
    return path


@pytest.mark.slow
def test_cli_detect_with_onnx(axial_clip, tiny_onnx, tmp_path, capsys):
    from dsops.cli import main

    tracker = tmp_path / "tracker.yaml"
    tracker.write_text("match: iou\nn_init: 5\nekf: {q_acc: 3.0, size_velocity: true}\n")
    rc = main(["detect", str(axial_clip / "images"), "--model", str(tiny_onnx), "--camera", "synth",
               "--conf", "0.0", "--max-frames", "6", "--out", str(tmp_path / "d.jsonl"),
               "--save-images", str(tmp_path / "vis"), "--save-video", str(tmp_path / "vis.mp4"), "--n-init", "1",
               "--tracker", str(tracker), "--refine", "--refine-fill", "0.25", "--coast", "--no-hidden", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["frames"] == 6 and doc["backend"] == "onnx" and doc["config"]["report_coasting"] is True
    assert doc["config"]["report_hidden"] is False
    assert doc["objects"] == doc["measured"] + doc["coasting_reported"] and doc["coasting_reported"] == doc["coasting"]
    tc = doc["config"]["tracker"]
    assert (tc["match"], tc["n_init"], tc["ekf"]["q_acc"], tc["ekf"]["size_velocity"]) == ("iou", 1, 3.0, True)
    assert (doc["config"]["refine"]["enabled"], doc["config"]["refine"]["fill"]) == (True, 0.25)
    docs = read_records(tmp_path / "d.jsonl")
    assert len(docs) == 6 and all(o["track_id"] is not None for d in docs for o in d["objects"])
    assert len(list((tmp_path / "vis").iterdir())) == 6
    import cv2

    cap = cv2.VideoCapture(str(tmp_path / "vis.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6 and int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 480
    cap.release()
    assert main(["detect", str(axial_clip / "images"), "--model", str(tmp_path / "m.tflite")]) == 2
    tracker.write_text("ekf: {q_accel: 3.0}\n")
    assert main(["detect", str(axial_clip / "images"), "--model", str(tiny_onnx), "--tracker", str(tracker)]) == 2
    assert "did you mean 'q_acc'" in capsys.readouterr().err
    # a width for a class the model lacks (a typo, another dataset's model) is refused, naming the model's classes
    assert main(["detect", str(axial_clip / "images"), "--model", str(tiny_onnx), "--width", "drone9=0.35"]) == 2
    assert "--width names drone9, a class the model does not detect" in capsys.readouterr().err
