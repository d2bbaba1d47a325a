"""The on-board loop as a library: frames -> detector -> EKF tracker -> similar-triangle ranging -> records.

    for rec in detect_stream(open_source("clip.mp4"), backend, DetectConfig(camera=get_camera("synth"))):
        ...  # FrameRecord: frame, time_s, objects (track id, class, confidence, box, distance or why not)

With tracking, an object is a confirmed track measured in this frame: its detection's confidence, its filtered box
and the distance of that box. A track that found no detection this frame coasts on the EKF's prediction. It is
reported when it is hidden behind another target (its prediction lies inside the box measured for another track:
a drone passing behind a nearer one; ``report_hidden``, on by default, ``hidden_by`` names that track), and any
coasting track with ``report_coasting`` (``dsops detect --coast``). Either is marked: ``matched`` false,
``coast_frames`` > 0, ``conf`` null (its last detection's confidence is ``last_conf``), and a distance, if any,
noted as predicted. Every frame counts its coasting tracks, reported or not.

Sources: an image, a folder of images (time = index / fps), a video file (time from CAP_PROP_POS_MSEC) or a
camera index (wall-clock time). Output: JSON Lines (one line per frame, schemas/detections.schema.json) or CSV
(one row per object), optionally annotated images or an mp4v video.
"""
from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from dsops.core.errors import UsageError
from dsops.core.image import read_image  # the one reader (stored pixels, EXIF ignored), as training reads them
from dsops.optics.camera import Camera
from dsops.deploy.ranging import Ranger
from dsops.deploy.refine import RefineConfig, refine
from dsops.deploy.tracker import Tracker, TrackerConfig

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")


@dataclass(frozen=True)
class Frame:
    index: int
    time_s: float
    name: str                  # file name, or "<video>#<index>"
    rgb: np.ndarray            # (H, W, 3) uint8


@dataclass
class Source:
    kind: str                  # image | folder | video | camera
    frames: Iterator[Frame]
    count: int | None          # None for cameras
    fps: float
    size: tuple[int, int] | None = None  # (w, h) when known up front
    close: Callable[[], None] = lambda: None


def open_source(spec: str | os.PathLike, fps: float = 30.0) -> Source:
    """An image, a folder of images, a video file, or a camera index ("0")."""
    import cv2

    s = str(spec)
    if s.isdigit() and not Path(s).exists():
        cap = cv2.VideoCapture(int(s))
        if not cap.isOpened():
            raise UsageError(f"camera {s} cannot be opened", fix="check the device index (ls /dev/video*)")
        cam_fps = cap.get(cv2.CAP_PROP_FPS) or fps
        return Source("camera", _video_frames(cap, f"camera{s}", cam_fps, wall_clock=True), None, cam_fps,
                      close=cap.release)
    path = Path(s)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTS)
        if not files:
            raise UsageError("no images in folder", file=str(path),
                             fix=f"expected files ending {', '.join(IMAGE_EXTS)}")
        gen = (Frame(i, i / fps, p.name, read_image(p)) for i, p in enumerate(files))
        return Source("folder", gen, len(files), fps)
    if not path.is_file():
        raise UsageError("source not found", file=str(path), fix="pass an image, a folder, a video or a camera index")
    if path.suffix.lower() in IMAGE_EXTS:
        return Source("image", iter([Frame(0, 0.0, path.name, read_image(path))]), 1, fps)
    if path.suffix.lower() in VIDEO_EXTS:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise UsageError("cannot open video", file=str(path), fix="check the codec (OpenCV/FFmpeg must read it)")
        vfps = cap.get(cv2.CAP_PROP_FPS) or fps
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        return Source("video", _video_frames(cap, path.name, vfps), n, vfps, size, cap.release)
    raise UsageError(f"unknown source type {path.suffix!r}", file=str(path),
                     fix=f"images: {', '.join(IMAGE_EXTS)}; videos: {', '.join(VIDEO_EXTS)}")


def _video_frames(cap, name: str, fps: float, wall_clock: bool = False) -> Iterator[Frame]:
    import cv2

    t0 = time.monotonic()
    i = 0
    while True:
        ok, bgr = cap.read()
        if not ok:
            return
        if wall_clock:
            t = time.monotonic() - t0
        else:
            ms = cap.get(cv2.CAP_PROP_POS_MSEC)
            # some containers report 0 for every frame; fall back to the nominal rate
            t = ms / 1000.0 if (ms > 0 or i == 0) else i / fps
        yield Frame(i, t, f"{name}#{i}", bgr[..., ::-1].copy())
        i += 1


@dataclass(frozen=True)
class DetectConfig:
    conf: float = 0.25
    iou: float = 0.7
    max_det: int = 100
    track: bool = True
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    camera: Camera | None = None          # None: no distances
    widths: dict = field(default_factory=dict)  # per-class width overrides, metres (None = unknown)
    refine: RefineConfig = field(default_factory=RefineConfig)  # zoomed re-detection of small targets
    report_coasting: bool = False         # also report tracks coasting on the prediction (marked matched: false)
    report_hidden: bool = True            # report coasting tracks hidden behind a measured one (marked hidden_by)

    def to_dict(self) -> dict:
        return {"conf": self.conf, "iou": self.iou, "max_det": self.max_det, "track": self.track,
                "tracker": self.tracker.to_dict(), "camera": self.camera.to_dict() if self.camera else None,
                "widths": dict(self.widths), "refine": self.refine.to_dict(), "report_coasting": self.report_coasting,
                "report_hidden": self.report_hidden}


@dataclass(frozen=True)
class ObjectRecord:
    track_id: int | None
    cls: int
    name: str
    conf: float | None                    # this frame's detection confidence; None when coasting
    xyxy: tuple[float, float, float, float]
    distance_m: float | None
    distance_note: str | None             # why distance_m is None, or that it is predicted (coasting)
    matched: bool = True                  # False: a coasting track (predicted box, no detection this frame)
    coast_frames: int = 0                 # consecutive frames without a detection
    last_conf: float | None = None        # coasting: the confidence of the track's last detection
    hidden_by: int | None = None          # coasting behind the target of this track id (its box covers this one)

    def to_dict(self) -> dict:
        return {"track_id": self.track_id, "cls": self.cls, "name": self.name, "conf": _round(self.conf, 5),
                "xyxy": [round(float(v), 3) for v in self.xyxy], "distance_m": _round(self.distance_m, 4),
                "distance_note": self.distance_note, "matched": self.matched, "coast_frames": self.coast_frames,
                "last_conf": _round(self.last_conf, 5), "hidden_by": self.hidden_by}


def _round(v: float | None, digits: int) -> float | None:
    return None if v is None else round(v, digits)


@dataclass(frozen=True)
class FrameRecord:
    frame: int
    time_s: float
    source: str
    width: int
    height: int
    objects: tuple[ObjectRecord, ...]
    latency_ms: float
    coasting: int = 0          # confirmed tracks without a detection this frame, whether reported or not

    def to_dict(self) -> dict:
        return {"frame": self.frame, "time_s": round(self.time_s, 6), "source": self.source, "width": self.width,
                "height": self.height, "latency_ms": round(self.latency_ms, 3), "coasting": self.coasting,
                "objects": [o.to_dict() for o in self.objects]}


def detect_stream(frames, backend, cfg: DetectConfig) -> Iterator[FrameRecord]:
    """Run detection (+ tracking + ranging) over frames; one FrameRecord per frame."""
    names = list(backend.names)
    ranger = None
    tracker = Tracker(cfg.tracker) if cfg.track else None
    for fr in frames:
        t0 = time.perf_counter()
        h, w = fr.rgb.shape[:2]
        if cfg.camera is not None and (ranger is None or (w, h) != (ranger.camera.width, ranger.camera.height)):
            # frames smaller/larger than the sensor (a resized stream): the camera scales with them
            cam = cfg.camera if (w, h) == (cfg.camera.width, cfg.camera.height) else cfg.camera.scaled_to(w, h)
            ranger = Ranger(cam, names, cfg.widths)
        dets = backend.detect(fr.rgb, conf=cfg.conf, iou=cfg.iou, max_det=cfg.max_det)
        if cfg.refine.enabled:
            predicted = tracker.predicted(fr.time_s) if tracker is not None else ()
            dets = refine(fr.rgb, dets, backend, cfg.refine, conf=cfg.conf, iou=cfg.iou, predicted=predicted)
        objs, coasting = [], 0
        if tracker is not None:
            for o in tracker.update(fr.time_s, dets.xyxy, dets.cls, dets.conf):
                coasting += not o.matched
                if o.matched or cfg.report_coasting or (cfg.report_hidden and o.hidden_by is not None):
                    objs.append(_record(o.id, o.cls, names, o.conf, o.xyxy, ranger, o.misses, o.size_held,
                                        o.hidden_by))
        else:
            for b, c, s in zip(dets.xyxy, dets.cls, dets.conf):
                objs.append(_record(None, int(c), names, float(s), b, ranger, 0))
        yield FrameRecord(fr.index, fr.time_s, fr.name, w, h, tuple(objs), 1e3 * (time.perf_counter() - t0),
                          coasting)


def _record(tid, cls, names, conf, xyxy, ranger, coast_frames: int, size_held: bool = False,
            hidden_by: int | None = None) -> ObjectRecord:
    """One reported object; ``coast_frames`` > 0: a coasting track, whose box and distance are predictions and whose
    ``conf`` (its last detection's) is kept apart as ``last_conf``; ``hidden_by``: the track whose box hides it.
    ``size_held``: measured, but its box overlapped another track's, so its width (and distance) are the track's
    prediction, which the note says."""
    name = names[cls] if 0 <= cls < len(names) else f"class{cls}"
    if ranger is None:
        d, note = None, "no camera profile given (--camera)"
    else:
        r = ranger.measure(xyxy, cls)
        d, note = r.distance_m, r.reason
    matched = coast_frames == 0
    if not matched and d is not None:
        note = f"predicted: the track's box {coast_frames} frame(s) after its last detection" + (
            f", hidden behind track {hidden_by}" if hidden_by is not None else "")
    elif size_held and d is not None:
        note = "predicted width: the detection overlaps another track's box (crossing), only its centre was measured"
    return ObjectRecord(tid, int(cls), name, float(conf) if matched else None, tuple(float(v) for v in xyxy), d,
                        note, matched, coast_frames, None if matched else float(conf),
                        None if matched else hidden_by)


@dataclass
class RunCounts:
    """A run's counts, each kind apart: measured objects (a detection this frame), coasting predictions (confirmed
    tracks without one; counted whether reported or not), those reported as hidden behind another target, and
    distinct tracks."""
    tracked: bool = True
    frames: int = 0
    measured: int = 0
    with_distance: int = 0      # measured objects with a distance
    coasting: int = 0
    coasting_reported: int = 0
    hidden_reported: int = 0    # of coasting_reported: hidden behind another track's measured box
    track_ids: set = field(default_factory=set)

    def add(self, rec: FrameRecord) -> None:
        self.frames += 1
        self.coasting += rec.coasting
        for o in rec.objects:
            if o.track_id is not None:
                self.track_ids.add(o.track_id)
            if o.matched:
                self.measured += 1
                self.with_distance += o.distance_m is not None
            else:
                self.coasting_reported += 1
                self.hidden_reported += o.hidden_by is not None

    def to_dict(self) -> dict:
        return {"frames": self.frames, "objects": self.measured + self.coasting_reported, "measured": self.measured,
                "with_distance": self.with_distance, "coasting": self.coasting,
                "coasting_reported": self.coasting_reported, "hidden_reported": self.hidden_reported,
                "tracks": len(self.track_ids) if self.tracked else None}

    def line(self) -> str:
        if not self.tracked:
            return (f"{self.frames} frames: {self.measured} detections ({self.with_distance} with a distance), raw "
                    "(no tracking)")
        head = f"{self.frames} frames: {self.measured} measured objects ({self.with_distance} with a distance)"
        hidden = f"{self.hidden_reported} hidden behind another target" if self.hidden_reported else ""
        rest = self.coasting - self.hidden_reported
        if self.coasting_reported > self.hidden_reported:
            shown = "reported, matched: false" + (f"; {hidden}" if hidden else "")
        elif hidden:
            shown = f"{hidden}, reported" + (f"; the other {rest} not (--coast reports them)" if rest else "")
        else:
            shown = "not reported; --coast reports them" if self.coasting else ""
        n = len(self.track_ids)
        return (head + f", {self.coasting} coasting predictions" + (f" ({shown})" if shown else "")
                + f", {n} track{'' if n == 1 else 's'}")


# --- output --------------------------------------------------------------------------------------------------
CSV_FIELDS = ("frame", "time_s", "source", "track_id", "cls", "name", "conf", "x1", "y1", "x2", "y2",
              "distance_m", "distance_note", "matched", "coast_frames", "last_conf", "hidden_by")


class RecordWriter:
    """JSON Lines (one line per frame) or CSV (one row per object), written to a temp file and renamed on close."""

    def __init__(self, path: str | os.PathLike, fmt: str | None = None):
        self.path = Path(path)
        self.fmt = fmt or ("csv" if self.path.suffix.lower() == ".csv" else "jsonl")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self._f = open(self._tmp, "w", encoding="utf-8", newline="")
        self._csv = None
        if self.fmt == "csv":
            self._csv = csv.writer(self._f)
            self._csv.writerow(CSV_FIELDS)

    def write(self, rec: FrameRecord) -> None:
        if self._csv is None:
            self._f.write(json.dumps(rec.to_dict()) + "\n")
            return
        for o in rec.objects:
            d = o.to_dict()
            blank = {k: "" if v is None else v for k, v in d.items()}
            self._csv.writerow([rec.frame, round(rec.time_s, 6), rec.source, blank["track_id"], o.cls, o.name,
                                blank["conf"], *d["xyxy"], blank["distance_m"], blank["distance_note"],
                                int(o.matched), o.coast_frames, blank["last_conf"], blank["hidden_by"]])

    def close(self, ok: bool = True) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        if ok:
            os.replace(self._tmp, self.path)
        else:
            os.unlink(self._tmp)


def read_records(path: str | os.PathLike) -> list[dict]:
    """Read a JSON Lines detection file back (validating each line against schemas/detections.schema.json)."""
    from dsops.core.schema import validate

    out = []
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f, 1):
            if line.strip():
                doc = json.loads(line)
                validate(doc, "detections", file=f"{path}:{i}")
                out.append(doc)
    return out


def palette(track_id: int | None, cls: int) -> tuple[int, int, int]:
    k = (track_id if track_id is not None else cls) * 2654435761 % 0xFFFFFF
    return (k & 0xFF) | 0x40, ((k >> 8) & 0xFF) | 0x40, ((k >> 16) & 0xFF) | 0x40


def annotate(rgb: np.ndarray, rec: FrameRecord, fps: float | None = None) -> np.ndarray:
    """A BGR copy with boxes, class, track id and distance drawn (OpenCV's built-in Hershey font)."""
    import cv2

    img = np.ascontiguousarray(rgb[..., ::-1])
    scale = max(0.4, min(img.shape[:2]) / 900)
    th = max(1, int(round(scale * 2)))
    for o in rec.objects:
        x1, y1, x2, y2 = (int(round(v)) for v in o.xyxy)
        col = palette(o.track_id, o.cls)
        cv2.rectangle(img, (x1, y1), (x2, y2), col, th if o.matched else 1, cv2.LINE_AA)
        label = (f"#{o.track_id} " if o.track_id is not None else "") + o.name
        label += (f" {o.conf:.2f}" if o.matched else f" hidden by #{o.hidden_by}" if o.hidden_by is not None
                  else f" coast {o.coast_frames}")
        if o.distance_m is not None:
            label += f" {'' if o.matched else '~'}{o.distance_m:.2f} m"
        (tw, tht), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, th)
        ty = y1 - 4 if y1 - tht - 6 > 0 else y2 + tht + 4
        cv2.rectangle(img, (x1, ty - tht - 3), (x1 + tw + 2, ty + 3), col, -1)
        cv2.putText(img, label, (x1 + 1, ty), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), th, cv2.LINE_AA)
    if fps is not None:
        cv2.putText(img, f"{fps:.1f} FPS", (8, int(24 * scale / 0.5)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (255, 255, 255), th, cv2.LINE_AA)
    return img
