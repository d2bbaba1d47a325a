"""Render synthetic drone datasets with exact truth: still images or frame sequences, VOC and/or YOLO + truth.json.

Layout written under ``out_dir``:
    images/<name>.jpg          RGB frames
    annotations/<name>.xml     LabelImg Pascal VOC (if "voc" in formats; background images get an object-less file)
    labels/<name>.txt          LabelImg YOLO, plus labels/classes.txt (if "yolo" in formats)
    truth.json                 config, camera, class widths and per-object truth (schemas/synth-truth.schema.json)
    camera.yaml                the camera profile of the frames (schemas/camera.schema.json), for detect/ranging

Every image is a pure function of (config, index): its random generator is seeded with (seed, stream, index), so
datasets are reproducible, and rendering can be split across worker processes without changing a byte.
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from dsops import __version__
from dsops.core.errors import UsageError
from dsops.core.geometry import box_iou, box_overlap
from dsops.core.io import atomic_write_json
from dsops.core.progress import progress_bar
from dsops.core.types import Box
from dsops.optics.camera import PROFILES, Camera, get_camera, save_camera
from dsops.optics.classes import CLASSES, GENERIC_WIDTH_RANGE, CLASS_WIDTHS
from dsops.synth import background as bgmod
from dsops.synth.drones import DroneModel, model_for
from dsops.synth.render import Pose, composite, finish, project

TRUTH_KIND = "dsops.synth.truth"
TRUTH_SCHEMA_VERSION = 1
TRAJECTORIES = ("axial", "lateral", "random")


@dataclass(frozen=True)
class SequenceConfig:
    """Frame sequences: ``clips`` clips of ``frames`` frames at ``fps``, one drone each flown along a trajectory.

    axial: along the optical axis from d0 to d1 metres (the ranging flight); lateral: across the view at a depth
    going from d0 to d1; random: a smooth random path (waypoints, cosine-interpolated) within [d0, d1].
    """
    clips: int = 2
    frames: int = 60
    fps: float = 30.0
    trajectory: str = "axial"
    d0: float = 5.0
    d1: float = 50.0
    cls: str = "drone1"
    offset: tuple[float, float] = (0.0, 0.0)  # axial: fixed lateral offset as fractions of the half image (x, y)
    name: str = "clip"                        # frames are named <name><clip:02d>_<frame:06d>.jpg
    first_clip: int = 0

    def __post_init__(self):
        if self.trajectory not in TRAJECTORIES:
            raise UsageError(f"unknown trajectory {self.trajectory!r}", fix=f"use one of {', '.join(TRAJECTORIES)}")
        if self.d0 <= 0 or self.d1 <= 0:
            raise UsageError("sequence d0 and d1 must be positive distances in metres")
        if self.cls not in CLASSES:
            raise UsageError(f"unknown class {self.cls!r}", fix=f"use one of {', '.join(CLASSES)}")


@dataclass(frozen=True)
class SynthConfig:
    num_images: int = 200
    camera: Camera = PROFILES["synth-vga"]
    classes: tuple[str, ...] = CLASSES
    max_objects: int = 3                       # objects per image: 1..max_objects, or 0 for background images
    background_fraction: float = 0.1
    # share of the 2nd..nth drones of an image placed overlapping one already placed (partly hiding it or hidden),
    # as crossing drones are; 0: no boxes overlap (IoU <= 0.05)
    overlap_fraction: float = 0.0
    # share of the drones of a horizon frame placed across its skyline (the sky's lower edge: treeline, rooftops),
    # where a box is hardest to delimit; 0: placed anywhere, like every other drone
    skyline_fraction: float = 0.0
    distance: dict = field(default_factory=dict)  # class -> [min_m, max_m]; default from width_px
    width_px: tuple[float, float] = (12.0, 150.0)  # target box widths when a class has no distance range
    pose: str = "random"                        # random: yaw 0-360, roll; fixed: yaw 0, roll 0 (box width = W f/(D s))
    elevation_deg: tuple[float, float] = (-5.0, 35.0)
    roll_deg: float = 12.0                      # random pose: roll uniform in [-roll_deg, roll_deg]
    backgrounds: tuple[str, ...] = bgmod.KINDS
    blur_max: float = 1.0                       # Gaussian defocus sigma (px), applied to half of the frames
    noise_max: float = 6.0                      # sensor noise sigma (grey levels)
    jpeg_quality: tuple[int, int] = (85, 95)
    formats: tuple[str, ...] = ("voc", "yolo")
    seed: int = 0
    name: str = "synth"                         # still images are named <name>_<index:06d>.jpg
    sequence: SequenceConfig | None = None      # set: render frame sequences instead of still images

    def __post_init__(self):
        unknown = [c for c in self.classes if c not in CLASSES]
        if unknown or not self.classes:
            raise UsageError(f"unknown classes {unknown}" if unknown else "no classes selected",
                             fix=f"choose from {', '.join(CLASSES)}")
        bad_fmt = [f for f in self.formats if f not in ("voc", "yolo")]
        if bad_fmt:
            raise UsageError(f"unknown formats {bad_fmt}", fix="formats are voc and/or yolo")
        bad_bg = [b for b in self.backgrounds if b not in bgmod.KINDS]
        if bad_bg or not self.backgrounds:
            raise UsageError(f"unknown backgrounds {bad_bg}", fix=f"choose from {', '.join(bgmod.KINDS)}")
        if self.pose not in ("random", "fixed"):
            raise UsageError(f"unknown pose {self.pose!r}", fix="pose is random or fixed")
        for c, rng in self.distance.items():
            if c not in CLASSES or len(rng) != 2 or not 0 < rng[0] <= rng[1]:
                raise UsageError(f"distance.{c}: {rng!r} is not a class with [min, max] metres, 0 < min <= max")
        if not 0 < self.width_px[0] <= self.width_px[1]:
            raise UsageError(f"width_px {self.width_px} must be 0 < min <= max")
        if not 0 <= self.overlap_fraction <= 1:
            raise UsageError(f"overlap_fraction {self.overlap_fraction} must be in [0, 1]")
        if not 0 <= self.skyline_fraction <= 1:
            raise UsageError(f"skyline_fraction {self.skyline_fraction} must be in [0, 1]")

    # --- serialisation (the same keys as schemas/synth.schema.json) -----------------------------------------
    def to_dict(self) -> dict:
        d = asdict(self)
        d["camera"] = self.camera.to_dict()
        d["distance"] = {k: list(v) for k, v in self.distance.items()}
        for k in ("classes", "width_px", "elevation_deg", "backgrounds", "jpeg_quality", "formats"):
            d[k] = list(d[k])
        if self.sequence is not None:
            d["sequence"] = {**asdict(self.sequence), "offset": list(self.sequence.offset)}
        else:
            del d["sequence"]
        return d

    @classmethod
    def from_dict(cls, d: dict, *, file: str | os.PathLike | None = None) -> "SynthConfig":
        from dsops.core.schema import validate

        validate(d, "synth", file=file)
        d = dict(d)
        cam = d.pop("camera", "synth-vga")
        camera = get_camera(cam)
        if "image_size" in d:
            camera = camera.with_size(*d.pop("image_size"))
        seq = d.pop("sequence", None)
        tuples = {k: tuple(d[k]) for k in ("classes", "width_px", "elevation_deg", "backgrounds", "jpeg_quality",
                                              "formats") if k in d}
        dist = {k: tuple(v) for k, v in (d.pop("distance", None) or {}).items()}
        sequence = SequenceConfig(**{**seq, "offset": tuple(seq.get("offset", (0.0, 0.0)))}) if seq else None
        return cls(**{**d, **tuples, "camera": camera, "distance": dist, "sequence": sequence})

    def distance_range(self, cls: str, width_m: float) -> tuple[float, float]:
        if cls in self.distance:
            return tuple(self.distance[cls])
        f = self.camera.focal_px
        return width_m * f / self.width_px[1], width_m * f / self.width_px[0]


@dataclass(frozen=True)
class SynthObject:
    cls: str
    box: Box                    # tight extent of the rendered object, continuous pixels
    distance_m: float           # depth along the optical axis (the D of D = W f / (p s))
    range_m: float              # Euclidean camera-to-centre distance
    width_m: float              # physical width W of this object
    projected_width_px: float   # = box width; equals W * f_px / D exactly for yaw = roll = 0
    pose: Pose
    position_m: tuple[float, float, float]

    def to_dict(self, classes: tuple[str, ...]) -> dict:
        extra = {"truncated": True} if self.box.truncated else {}
        return {**extra, "cls": self.cls, "cls_id": classes.index(self.cls), "xyxy": list(self.box.xyxy),
                "distance_m": self.distance_m, "range_m": self.range_m, "width_m": self.width_m,
                "projected_width_px": self.projected_width_px, "yaw_deg": self.pose.yaw_deg,
                "roll_deg": self.pose.roll_deg, "elevation_deg": self.pose.elevation_deg,
                "position_m": list(self.position_m)}


# --- one frame -----------------------------------------------------------------------------------------------
def _sample_pose(cfg: SynthConfig, rng: np.random.Generator) -> Pose:
    elev = float(rng.uniform(*cfg.elevation_deg))
    if cfg.pose == "fixed":
        return Pose(0.0, 0.0, elev)
    return Pose(float(rng.uniform(0, 360)), float(rng.uniform(-cfg.roll_deg, cfg.roll_deg)), elev)


# an overlapping pair: the share of the smaller box the other covers, so that the hidden drone keeps a visible part
OVERLAP_RANGE = (0.15, 0.6)


def _place(cfg: SynthConfig, rng: np.random.Generator, cls: str, placed: list, overlap: bool = False,
           skyline: np.ndarray | None = None):
    """Draw a class instance at a random depth/pose and a position where its whole box fits, not overlapping
    already placed boxes, or, with ``overlap``, overlapping one of them (picked at random) by OVERLAP_RANGE of the
    smaller box and no other; with ``skyline`` (the sky's lower edge per column), its box centre within a quarter
    of its height of that edge. Returns (model, pose, position, projection) or None after 20 tries."""
    cam = cfg.camera
    model = model_for(cls, rng)
    lo, hi = cfg.distance_range(cls, model.width_m)
    target = int(rng.integers(len(placed))) if overlap else -1
    for _ in range(20):
        Z = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        pose = _sample_pose(cfg, rng)
        light = float(rng.uniform(0.8, 1.15))
        p0 = project(model, pose, cam, (0.0, 0.0, Z), light)
        x1, y1, x2, y2 = p0.box
        bw, bh = x2 - x1, y2 - y1
        if bw > cam.width - 4 or bh > cam.height - 4:
            hi = max(lo, Z * 0.9)  # too close for this frame: move the range out
            continue
        if target < 0:
            du = rng.uniform(1 - x1, cam.width - 1 - x2)
            if skyline is None:
                dv = rng.uniform(1 - y1, cam.height - 1 - y2)
            else:
                edge = float(skyline[int(np.clip((x1 + x2) / 2 + du, 0, len(skyline) - 1))])
                dv = edge + rng.uniform(-0.25, 0.25) * bh - (y1 + y2) / 2
        else:  # centre offset from the target's centre: a fraction of the half-sums of the two boxes' sides
            tx1, ty1, tx2, ty2 = placed[target]
            sx, sy = rng.choice([-1.0, 1.0], 2)
            du = (tx1 + tx2) / 2 + sx * rng.uniform(0.2, 0.8) * (tx2 - tx1 + bw) / 2 - (x1 + x2) / 2
            dv = (ty1 + ty2) / 2 + sy * rng.uniform(0.0, 0.6) * (ty2 - ty1 + bh) / 2 - (y1 + y2) / 2
        box = (x1 + du, y1 + dv, x2 + du, y2 + dv)
        if box[0] < 1 or box[1] < 1 or box[2] > cam.width - 1 or box[3] > cam.height - 1:
            continue
        others = [b for i, b in enumerate(placed) if i != target]
        if others and box_iou([box], others).max() > 0.05:
            continue
        if target >= 0 and not OVERLAP_RANGE[0] <= box_overlap([box], [placed[target]])[0, 0] <= OVERLAP_RANGE[1]:
            continue
        k = cam.focal_px / Z
        return model, pose, (du / k, dv / k, Z), p0.shifted(du, dv)
    return None


def _obj(cls, model, pose, pos, proj, classes) -> SynthObject:
    x1, y1, x2, y2 = proj.box
    return SynthObject(cls, Box(classes.index(cls), x1, y1, x2, y2), pos[2], float(np.linalg.norm(pos)),
                       model.width_m, x2 - x1, pose, tuple(float(v) for v in pos))


def _haze(rng, Z):
    return float(min(0.5, 1 - math.exp(-Z / rng.uniform(300, 3000))))


def render_image(cfg: SynthConfig, index: int) -> tuple[np.ndarray, list[SynthObject], str]:
    """One still image: (uint8 RGB HxWx3, objects far to near, background kind). Pure in (cfg, index)."""
    rng = np.random.default_rng([cfg.seed, 0, index])
    cam = cfg.camera
    kind = cfg.backgrounds[int(rng.integers(len(cfg.backgrounds)))]
    img, skyline = bgmod.background_and_skyline(rng, cam.height, cam.width, kind)
    n = 0 if rng.random() < cfg.background_fraction else int(rng.integers(1, cfg.max_objects + 1))
    placed, drawn = [], []
    for _ in range(n):
        cls = cfg.classes[int(rng.integers(len(cfg.classes)))]
        # drawn only when asked for, so that overlap_fraction 0 renders what it rendered before the option existed
        overlap = bool(placed) and cfg.overlap_fraction > 0 and rng.random() < cfg.overlap_fraction
        on_skyline = (not overlap and skyline is not None and cfg.skyline_fraction > 0
                      and rng.random() < cfg.skyline_fraction)   # drawn only when asked for, likewise
        got = _place(cfg, rng, cls, placed, overlap, skyline if on_skyline else None)
        if got is None:
            continue
        placed.append(got[3].box)
        drawn.append((cls, *got))
    drawn.sort(key=lambda t: -t[3][2])  # far to near, so near drones occlude far ones
    objects = []
    for cls, model, pose, pos, proj in drawn:
        composite(img, proj, _haze(rng, pos[2]), img[cam.height // 2, cam.width // 2])
        objects.append(_obj(cls, model, pose, pos, proj, cfg.classes))
    return finish(img, rng, blur_max=cfg.blur_max, noise_max=cfg.noise_max), objects, kind


def _trajectory(seq: SequenceConfig, cam: Camera, rng: np.random.Generator, width_m: float):
    """Per-frame (X, Y, Z) object centre in metres for one clip."""
    t = np.linspace(0.0, 1.0, seq.frames)
    if seq.trajectory == "axial":
        Z = seq.d0 + (seq.d1 - seq.d0) * t
        fx, fy = seq.offset
        X = fx * (cam.width / 2) * Z / cam.focal_px
        Y = fy * (cam.height / 2) * Z / cam.focal_px
        return np.stack([X, Y, Z], 1)
    if seq.trajectory == "lateral":
        Z = seq.d0 + (seq.d1 - seq.d0) * t
        half = (cam.width / 2 - width_m * cam.focal_px / Z.min() / 2 - 2) * 0.9
        u = -half + 2 * half * t
        v = rng.uniform(-0.3, 0.3) * cam.height / 2
        return np.stack([u * Z / cam.focal_px, v * Z / cam.focal_px * np.ones_like(t), Z], 1)
    # random: waypoints in normalised image coords and depth, cosine-interpolated between them
    n_way = max(2, seq.frames // 30 + 2)
    lo, hi = sorted((seq.d0, seq.d1))
    wz = np.exp(rng.uniform(math.log(lo), math.log(hi), n_way))
    wu = rng.uniform(-0.6, 0.6, n_way)
    wv = rng.uniform(-0.5, 0.5, n_way)
    s = t * (n_way - 1)
    i = np.minimum(s.astype(int), n_way - 2)
    f = (1 - np.cos((s - i) * math.pi)) / 2
    Z = wz[i] * (1 - f) + wz[i + 1] * f
    u = (wu[i] * (1 - f) + wu[i + 1] * f) * cam.width / 2
    v = (wv[i] * (1 - f) + wv[i + 1] * f) * cam.height / 2
    return np.stack([u * Z / cam.focal_px, v * Z / cam.focal_px, Z], 1)


@dataclass(frozen=True)
class _Flyer:
    """One drone of a clip: its model, path (frames, 3) in metres, starting pose, yaw rate (deg/s) and lighting."""
    cls: str
    model: DroneModel
    path: np.ndarray
    pose: Pose
    yaw_rate: float
    light: float


def _flyer(cfg: SynthConfig, rng: np.random.Generator, seq: SequenceConfig) -> _Flyer:
    model = model_for(seq.cls, rng)
    path = _trajectory(seq, cfg.camera, rng, model.width_m)
    pose = _sample_pose(cfg, rng)
    yaw_rate = 0.0 if cfg.pose == "fixed" else float(rng.uniform(-30, 30))  # deg/s
    return _Flyer(seq.cls, model, path, pose, yaw_rate, float(rng.uniform(0.85, 1.1)))


def render_clip(cfg: SynthConfig, clip: int, *, draw: bool = True):
    """Yield (frame index, time s, uint8 RGB, objects, background kind) for one clip: static background, one
    moving drone. ``draw=False`` skips the pixels (image None) and yields the same truth, for truth-only work."""
    rng = np.random.default_rng([cfg.seed, 1, clip])
    kind = cfg.backgrounds[int(rng.integers(len(cfg.backgrounds)))]
    bg = bgmod.background(rng, cfg.camera.height, cfg.camera.width, kind)  # drawn even without pixels: same truth
    drone = _flyer(cfg, rng, cfg.sequence)
    yield from _fly(cfg, clip, bg, kind, [drone], _haze(rng, float(drone.path[:, 2].mean())), draw)


def render_crossing(cfg: SynthConfig, clip: int, near_m: float, far_m: float, *, draw: bool = True):
    """Like ``render_clip``, with two drones of ``cfg.sequence.cls`` crossing on one image row: one at ``near_m``
    flying left to right, one at ``far_m`` right to left; mid-way the near one hides part of the far one. Objects
    are listed near drone first in every frame (both stay in view)."""
    if not 0 < near_m < far_m:
        raise UsageError(f"a crossing needs 0 < near_m < far_m, got {near_m} and {far_m}")
    rng = np.random.default_rng([cfg.seed, 3, clip])
    kind = cfg.backgrounds[int(rng.integers(len(cfg.backgrounds)))]
    bg = bgmod.background(rng, cfg.camera.height, cfg.camera.width, kind)
    near = _flyer(cfg, rng, replace(cfg.sequence, trajectory="lateral", d0=near_m, d1=near_m))
    far = _flyer(cfg, rng, replace(cfg.sequence, trajectory="lateral", d0=far_m, d1=far_m))
    # mirrored (right to left) and moved onto the near drone's image row: same v = Y f / Z
    far = replace(far, path=far.path * [-1.0, 0.0, 1.0] + [0.0, 1.0, 0.0] * near.path * (far_m / near_m))
    yield from _fly(cfg, clip, bg, kind, [near, far], _haze(rng, (near_m + far_m) / 2), draw)


def _fly(cfg: SynthConfig, clip: int, bg: np.ndarray, kind: str, drones: list[_Flyer], haze: float, draw: bool):
    """The frames of a clip: the drones composited far to near on the static background; objects in ``drones``
    order (those in view)."""
    cam = cfg.camera
    blur_max = cfg.blur_max * 0.5  # a fixed camera: keep per-frame defocus mild
    for f in range(len(drones[0].path)):
        frng = np.random.default_rng([cfg.seed, 2, clip, f])
        t = f / cfg.sequence.fps
        img = bg.copy() if draw else None
        objs = {}
        for k in sorted(range(len(drones)), key=lambda k: -drones[k].path[f, 2]):
            d, pos = drones[k], drones[k].path[f]
            pose = replace(d.pose, yaw_deg=(d.pose.yaw_deg + d.yaw_rate * t) % 360)
            proj = project(d.model, pose, cam, tuple(pos), d.light)
            if draw:
                composite(img, proj, haze, bg[cam.height // 2, cam.width // 2])
            x1, y1, x2, y2 = proj.box
            if x2 > 0 and y2 > 0 and x1 < cam.width and y1 < cam.height:
                o = _obj(d.cls, d.model, pose, tuple(float(v) for v in pos), proj, cfg.classes)
                inside = x1 >= 0 and y1 >= 0 and x2 <= cam.width and y2 <= cam.height
                if not inside:
                    o = replace(o, box=replace(o.box.clipped(cam.width, cam.height), truncated=True))
                objs[k] = o
        frame = finish(img, frng, blur_max=blur_max, noise_max=cfg.noise_max, motion_blur_p=0.0) if draw else None
        yield f, t, frame, [objs[k] for k in sorted(objs)], kind


# --- writing -------------------------------------------------------------------------------------------------
def _put(path: Path, data: bytes) -> None:
    """Write-then-rename without fsync: a crash never leaves a half-written file under its final name, and
    bulk rendering is not throttled by three fsyncs per image. truth.json (fsynced, written last) marks a
    complete dataset."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _write_frame(cfg: SynthConfig, out: Path, stem: str, img: np.ndarray, objects: list[SynthObject],
                 quality: int) -> None:
    import cv2

    from dsops.formats import voc, yolo

    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for {stem}")
    image_path = out / "images" / f"{stem}.jpg"
    _put(image_path, buf.tobytes())
    boxes = [o.box for o in objects]
    h, w = img.shape[:2]
    if "voc" in cfg.formats:
        # LabelImg's XML; exact float corners round to the nearest integer (LabelImg itself truncates clicks)
        _put(out / "annotations" / f"{stem}.xml",
             voc.to_bytes(filename=f"{stem}.jpg", width=w, height=h, boxes=boxes, classes=list(cfg.classes),
                          folder="images", path=str(image_path.resolve()), truncated="either", rounding="nearest"))
    if "yolo" in cfg.formats:
        _put(out / "labels" / f"{stem}.txt", yolo.to_text(boxes, w, h).encode("utf-8"))


def _record(cfg, stem, objects, kind, **extra) -> dict:
    return {"image": f"images/{stem}.jpg", "width": cfg.camera.width, "height": cfg.camera.height,
            "background": kind, **extra, "objects": [o.to_dict(cfg.classes) for o in objects]}


def _still_task(args) -> dict:
    cfg, out, i = args
    img, objects, kind = render_image(cfg, i)
    stem = f"{cfg.name}_{i:06d}"
    q = int(np.random.default_rng([cfg.seed, 3, i]).integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
    _write_frame(cfg, out, stem, img, objects, q)
    return _record(cfg, stem, objects, kind)


def _clip_task(args) -> list[dict]:
    cfg, out, c = args
    seq = cfg.sequence
    recs = []
    for f, t, img, objects, kind in render_clip(cfg, c):
        stem = f"{seq.name}{c:02d}_{f:06d}"
        _write_frame(cfg, out, stem, img, objects, cfg.jpeg_quality[1])
        recs.append(_record(cfg, stem, objects, kind, clip=f"{seq.name}{c:02d}", frame=f, time_s=t))
    return recs


def _worker_init() -> None:
    import cv2

    cv2.setNumThreads(1)  # one process per core already; OpenCV's own pool would oversubscribe


def render_dataset(out_dir: str | os.PathLike, config: SynthConfig, *, workers: int = 1,
                   progress: bool = True) -> Path:
    """Render ``config`` into ``out_dir`` (created); returns the path of truth.json."""
    out = Path(out_dir)
    for sub in ["images"] + (["annotations"] if "voc" in config.formats else []) + \
               (["labels"] if "yolo" in config.formats else []):
        (out / sub).mkdir(parents=True, exist_ok=True)
    if config.sequence is None:
        tasks, fn, unit = [(config, out, i) for i in range(config.num_images)], _still_task, "img"
    else:
        s = config.sequence
        tasks, fn, unit = [(config, out, c) for c in range(s.first_clip, s.first_clip + s.clips)], _clip_task, "clip"
    bar = progress_bar(total=len(tasks), unit=unit, desc="synth", enabled=progress, leave=True)
    records = []
    if workers > 1:
        import multiprocessing as mp

        # spawn, not fork: a forked child inherits OpenCV's and OpenMP's thread pools mid-state and can hang
        with mp.get_context("spawn").Pool(workers, initializer=_worker_init) as pool:
            for r in pool.imap(fn, tasks, chunksize=max(1, len(tasks) // (workers * 8))):
                records.extend(r if isinstance(r, list) else [r])
                bar.update()
    else:
        for t in tasks:
            r = fn(t)
            records.extend(r if isinstance(r, list) else [r])
            bar.update()
    bar.close()
    if "yolo" in config.formats:
        from dsops.formats import yolo

        yolo.write_classes(out / "labels" / "classes.txt", list(config.classes))
    truth = {
        "kind": TRUTH_KIND, "schema_version": TRUTH_SCHEMA_VERSION, "dsops_version": __version__,
        "config": config.to_dict(), "camera": config.camera.to_dict(), "classes": list(config.classes),
        "class_widths": {c: CLASS_WIDTHS[c] for c in config.classes},
        "generic_width_range_m": list(GENERIC_WIDTH_RANGE), "images": records,
    }
    # the exact camera of these frames, ready for `dsops detect --camera OUT/camera.yaml` and ranging
    save_camera(config.camera, out / "camera.yaml")
    path = out / "truth.json"
    atomic_write_json(path, truth, indent=None)
    return path


def read_truth(path: str | os.PathLike) -> dict:
    """Load and validate a truth.json (or the dataset folder holding it)."""
    import json

    from dsops.core.errors import DataError
    from dsops.core.schema import validate

    path = Path(path)
    if path.is_dir():
        path = path / "truth.json"
    if not path.is_file():
        raise DataError("synthetic truth file not found", file=str(path), fix="render it with `dsops synth`")
    with open(path, encoding="utf-8") as f:
        doc = json.load(f)
    validate(doc, "synth-truth", file=path)
    return doc
