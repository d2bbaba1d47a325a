"""Monocular ranging against exact truth, as in the paper's Table 9: drones flown along the optical axis of the
`synth` camera (1920x1080, 2.9 um pitch) at 30 fps, each frame's box turned into a distance by similar triangles,
scored as the mean relative error |d_real - d_mea| / d_real per flight (one range and lens) and per range.

The flights (``FLIGHTS``, the benchmark's settings): drone2 (0.15 m) at 0.5-5 m (1 m/s) behind a 12 mm lens;
drone1 (0.62 m) at 2-50 m (5 m/s) behind 12, 16, 25, 35 and 50 mm lenses. A flight's near end starts where the
drone first fits in 90 % of the frame width (the covered range is reported). The boxes come from:

  truth          the exact rendered boxes (fixed pose): 0 by construction, a check of the pinhole chain
  labelimg       the boxes as LabelImg's VOC integers store them (what a hand-labelled truth gives)
  yaw            exact boxes of a drone at a random heading turning at up to 30 deg/s: the pose error that
                 similar triangles cannot see (the box width is not W f / (D s) unless the drone faces the camera)
  sim-raw/-ekf   truth + 3 % detector-like box noise, 10 % missed frames: raw boxes, the paper's EKF, and the
  /-ekf-sv       EKF with the size-velocity extension
  model-*        with a model: the detector's whole-frame boxes (raw, EKF, EKF + size velocity), frames rendered
                 and run through the shared letterbox + post-processing
  zoom-*         with a model and ``refine``: the same detector, each box re-detected on a zoomed crop around it
                 (dsops.deploy.refine, `dsops detect --refine`)
  *-cal          with ``calibrate`` N: the EKF + size-velocity boxes ranged with f/s fitted by `dsops range
                 calibrate` from N frames of another flight (other background, other seed) at known distances;
                 *-calo: f/s and a constant box-width offset (`dsops range calibrate --offset`)

``evaluate_ranging`` returns the report (schemas/range-eval.schema.json); ``table_lines`` is the table
benchmarks/ranging.py prints and the range_eval stage writes; ``plot_ranging`` draws the error per distance band
per method. A detector for the model-* columns must see drones from ~17 px to ~580 px wide after the letterbox
(1920x1080 frames shrink 3x at imgsz 640): the one measured in benchmarks/results/ranging-synth.json is trained by pipelines/ranging.yaml.
"""
from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from dsops.core.errors import DataError, UsageError
from dsops.core.io import jsonable
from dsops.deploy.ekf import EKFConfig
from dsops.deploy.metrics import match_truth, mean_relative_error, range_error_stats
from dsops.deploy.ranging import Measurement, Ranger, calibrate
from dsops.deploy.refine import RefineConfig, RefineKeys, refine
from dsops.deploy.simulate import noisy
from dsops.deploy.tracker import Tracker, TrackerConfig
from dsops.inference import Backend
from dsops.optics.camera import PROFILES
from dsops.optics.classes import CLASS_WIDTHS
from dsops.synth.dataset import SequenceConfig, SynthConfig, render_clip

REPORT_KIND = "dsops.range-eval"
REPORT_SCHEMA_VERSION = 1
PAPER = {"0.5-5 m": 0.0418, "2-50 m": 0.0240}   # the paper's Table 9, mean relative error
NAMES = ("drone1", "drone2", "drone3", "drone")  # the ranger's classes (widths: dsops/optics/classes.py)
CAMERA = "synth"                                 # the flights' camera profile; each flight sets its lens
BASE_METHODS = ("truth", "labelimg", "yaw", "sim-raw", "sim-ekf", "sim-ekf-sv")
TRACKED = ("raw", "ekf", "ekf-sv")               # model-* and zoom-*: raw boxes, EKF, EKF + size velocity


@dataclass(frozen=True)
class Flight:
    """One axial flight: a row of the table."""
    range: str          # the range it belongs to (rows are averaged per range; PAPER names the paper's figure)
    cls: str            # the drone flown (a class of NAMES with a known width)
    focal_mm: float     # the lens on the synth camera
    d0: float           # nearest distance, m (raised to where the drone fits in 90 % of the frame width)
    d1: float           # farthest distance, m
    speed_m_s: float    # along the axis (times RangingConfig.speed_scale)
    seed: int           # renders; the simulated detector draws from 100 + seed, the calibration flight 1000 + seed

    def __post_init__(self):
        if self.cls not in NAMES or CLASS_WIDTHS.get(self.cls) is None:
            raise UsageError(f"flight class {self.cls!r} has no known width",
                             fix=f"choose one of {', '.join(c for c in NAMES if CLASS_WIDTHS.get(c))}")
        if not 0 < self.d0 < self.d1 or self.focal_mm <= 0 or self.speed_m_s <= 0:
            raise UsageError(f"flight {self.range} at {self.focal_mm:g} mm: need 0 < d0 < d1, focal_mm > 0 and "
                             f"speed_m_s > 0 (got d0 {self.d0}, d1 {self.d1}, speed {self.speed_m_s})")


FLIGHTS = (Flight("0.5-5 m", "drone2", 12.0, 0.5, 5.0, 1.0, 0),) + tuple(
    Flight("2-50 m", "drone1", float(f), 2.0, 50.0, 5.0, k) for k, f in enumerate((12, 16, 25, 35, 50), start=1))


@dataclass(frozen=True)
class RangingConfig(RefineKeys):
    """range_eval's params; ``refine`` (RefineKeys) adds the zoom-* columns."""
    flights: tuple[Flight, ...] = FLIGHTS
    fps: float = 30.0
    speed_scale: float = 1.0           # multiplies every flight's speed: larger = fewer frames
    conf: float = 0.25                 # detector confidence threshold
    imgsz: int | None = None           # detector input size (None: the model's)
    calibrate: int = 0                 # N frames of a separate flight for the *-cal columns (0: off)
    bands_m: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)  # the report's and plot's distance bands

    def __post_init__(self):
        if not self.flights:
            raise UsageError("no flights to range", fix="give at least one flight (default: the six of FLIGHTS)")
        if self.fps <= 0 or self.speed_scale <= 0 or self.calibrate < 0 or self.calibrate == 1:
            raise UsageError("fps and speed_scale must be > 0 and calibrate 0 (off) or at least 2 frames")
        if list(self.bands_m) != sorted(self.bands_m) or len(self.bands_m) < 2:
            raise UsageError(f"bands_m must be at least two increasing edges, got {list(self.bands_m)}")
        super().__post_init__()

    @property
    def zoom(self) -> RefineConfig | None:
        return self.refine_config() if self.refine else None

    @classmethod
    def from_dict(cls, d: dict) -> "RangingConfig":
        d = dict(d)
        if "flights" in d:
            d["flights"] = tuple(Flight(**f) for f in d["flights"])
        if "bands_m" in d:
            d["bands_m"] = tuple(d["bands_m"])
        return cls(**d)

    def to_dict(self) -> dict:
        d = asdict(self)
        return {**d, "flights": [dict(f) for f in d["flights"]], "bands_m": list(self.bands_m)}


def clip(flight: Flight, fps: float, speed: float, *, seed: int, yaw: bool = False, render: bool = True,
         frames: int | None = None):
    """(camera, covered d0, [(time, RGB or None, object)], background kind) of one axial flight."""
    cam = PROFILES[CAMERA].with_lens(flight.focal_mm)
    cls = flight.cls
    d0 = max(flight.d0, CLASS_WIDTHS[cls] * cam.focal_px / (0.9 * cam.width))  # the drone must fit in the frame
    frames = frames or max(2, int(round((flight.d1 - d0) / speed * fps)) + 1)
    seq = SequenceConfig(clips=1, frames=frames, fps=fps, trajectory="axial", d0=d0, d1=flight.d1, cls=cls)
    cfg = SynthConfig(camera=cam, classes=NAMES, pose="random" if yaw else "fixed", elevation_deg=(10.0, 10.0),
                      roll_deg=0.0, sequence=seq, seed=seed, noise_max=3.0)
    out, kind = [], None
    for _, t, img, objs, kind in render_clip(cfg, 0, draw=render):
        out.append((t, img, objs[0]))
    return cam, d0, out, kind


def track_widths(times, boxes, ekf: EKFConfig):
    """Per frame the filtered box (or None) of a single-target track fed with ``boxes`` (None = missed)."""
    tr = Tracker(TrackerConfig(ekf=ekf, n_init=1))
    est = []
    for t, b in zip(times, boxes):
        outs = tr.update(t, [] if b is None else [b], [] if b is None else [0])
        o = max(outs, key=lambda k: (k.matched, -k.id)) if outs else None
        est.append(o.xyxy if (o is not None and o.matched) else None)
    return est


def pick(dets, cls_id, truth_xyxy):
    """The detection of class ``cls_id`` that matches the true box (IoU >= 0.3), or None."""
    keep = [i for i in range(len(dets)) if int(dets.cls[i]) == cls_id]
    pairs = match_truth(np.array([truth_xyxy]), dets.xyxy[keep], iou_min=0.3)
    return dets.xyxy[keep][pairs[0][1]] if pairs else None


def detect_variants(backend: Backend, zoom: RefineConfig | None, img, truth_xyxy, cls_id, conf):
    """{variant: (matched box or None, seconds)}: the whole-frame pass ("model") and, with ``zoom``, the same
    pass plus refinement ("zoom", timed from the start of the whole-frame pass)."""
    t0 = time.perf_counter()
    d = backend.detect(img, conf=conf)
    out = {"model": (pick(d, cls_id, truth_xyxy), time.perf_counter() - t0)}
    if zoom is not None:
        dz = refine(img, d, backend, zoom, conf=conf)
        out["zoom"] = (pick(dz, cls_id, truth_xyxy), time.perf_counter() - t0)
    return out


def calibration_boxes(backend, zoom, flight: Flight, n, seed, conf, cls_id):
    """A separate 'tape-measured' flight: n frames evenly spaced over the range, another background and drone
    instance (seed); per variant a list of (true distance, detected box or None)."""
    _, _, frames, _ = clip(flight, 30.0, 1.0, seed=seed, frames=n)
    out = {}
    for _, img, o in frames:
        for name, (box, _) in detect_variants(backend, zoom, img, o.box.xyxy, cls_id, conf).items():
            out.setdefault(name, []).append((o.distance_m, box))
    return out


def errors(ranger, cls_id, real, boxes, pooled: list | None = None):
    """(mean relative error, frames with a box) of ``boxes`` against the true distances ``real``; each frame's
    (true distance, relative error) is appended to ``pooled``."""
    pairs = [(d, ranger.measure(b, cls_id).distance_m) for d, b in zip(real, boxes) if b is not None]
    if pooled is not None:
        pooled.extend((float(d), abs(m - d) / d) for d, m in pairs)
    return mean_relative_error(*zip(*pairs)) if pairs else float("nan"), len(pairs)


def columns(cfg: RangingConfig, with_model: bool) -> list[str]:
    """The methods measured, in table order."""
    cols = list(BASE_METHODS)
    variants = (["model"] + (["zoom"] if cfg.refine else [])) if with_model else []
    cols += [f"{v}-{m}" for v in variants for m in TRACKED]
    if cfg.calibrate:
        cols += [f"{v}-{c}" for v in variants for c in ("cal", "calo")]
    return cols


def evaluate_flight(flight: Flight, cfg: RangingConfig, backend: Backend | None, pooled: dict,
                    notes: list, progress=None) -> dict:
    """One row: every method's mean relative error on one flight (each frame's error also into ``pooled``)."""
    zoom = cfg.zoom
    speed = flight.speed_m_s * cfg.speed_scale
    cam, d0_eff, frames, kind = clip(flight, cfg.fps, speed, seed=flight.seed, render=backend is not None)
    ranger = Ranger(cam, NAMES)
    cid = NAMES.index(flight.cls)
    times = [t for t, _, _ in frames]
    real = np.array([o.distance_m for _, _, o in frames])
    truth = [o.box.xyxy for _, _, o in frames]

    def err(method, boxes, distances=real, ranger=ranger):
        return errors(ranger, cid, distances, boxes, pooled.setdefault(method, []))

    r = {"range": flight.range, "class": flight.cls, "focal_mm": flight.focal_mm, "d0": round(d0_eff, 3),
         "d1": flight.d1, "frames": len(frames), "speed_m_s": speed, "seed": flight.seed, "background": kind}
    r["truth"], _ = err("truth", truth)
    vocint = [(max(1, round(b[0])), b[1], round(b[2]), b[3]) for b in truth]
    r["labelimg"], _ = err("labelimg", vocint)
    _, _, yawed, _ = clip(flight, cfg.fps, speed, seed=flight.seed, yaw=True, render=False)
    r["yaw"], _ = err("yaw", [o.box.xyxy for _, _, o in yawed], np.array([o.distance_m for _, _, o in yawed]))
    sim = noisy(np.random.default_rng(100 + flight.seed), np.array(truth), pos_frac=0.03, size_frac=0.03, drop=0.1)
    r["sim-raw"], _ = err("sim-raw", sim)
    r["sim-ekf"], _ = err("sim-ekf", track_widths(times, sim, EKFConfig()))
    r["sim-ekf-sv"], _ = err("sim-ekf-sv", track_widths(times, sim, EKFConfig(size_velocity=True)))
    if backend is None:
        return r
    if flight.cls not in backend.names:
        notes.append(f"the model has no class {flight.cls!r} (its classes: {backend.names}): no model columns for "
                     f"{flight.range} at {flight.focal_mm:g} mm")
        for name in ("model", "zoom"):
            r.update({f"{name}-raw": float("nan"), f"{name}-hits": 0, f"{name}-ekf": float("nan"),
                      f"{name}-ekf-sv": float("nan"), f"{name}-cal": float("nan"), f"{name}-calo": float("nan")})
        return r
    model_cid = list(backend.names).index(flight.cls)
    found, spent = {}, {}
    shown = progress(frames, total=len(frames), desc=f"{flight.range} {flight.focal_mm:g} mm") if progress \
        else frames
    for (_, img, o) in shown:
        for name, (box, sec) in detect_variants(backend, zoom, img, o.box.xyxy, model_cid, cfg.conf).items():
            found.setdefault(name, []).append(box)
            spent[name] = spent.get(name, 0.0) + sec
    r.update({f"{v}-ms": 1e3 * s / len(frames) for v, s in spent.items()})
    variants = list(found.items())
    if cfg.calibrate:
        cal = calibration_boxes(backend, zoom, flight, cfg.calibrate, seed=1000 + flight.seed, conf=cfg.conf,
                                cls_id=model_cid)
    for name, boxes in variants:
        r[f"{name}-raw"], r[f"{name}-hits"] = err(f"{name}-raw", boxes)
        r[f"{name}-ekf"], _ = err(f"{name}-ekf", track_widths(times, boxes, EKFConfig()))
        sv = track_widths(times, boxes, EKFConfig(size_velocity=True))
        r[f"{name}-ekf-sv"], _ = err(f"{name}-ekf-sv", sv)
        if cfg.calibrate:
            ms = [Measurement(flight.cls, float(b[2] - b[0]), d) for d, b in cal[name] if b is not None]
            for col, offset in ((f"{name}-cal", False), (f"{name}-calo", True)):
                try:
                    cam_cal, rep = calibrate(ms, cam, offset=offset)
                except DataError as e:
                    notes.append(f"no {col} at {flight.focal_mm:g} mm: {e} ({len(ms)} of {cfg.calibrate} frames "
                                 "found)")
                    r[col] = float("nan")
                    continue
                r[col], _ = err(col, sv, ranger=Ranger(cam_cal, NAMES))
                r[f"{col}-focal"] = rep["calibrated_focal_px"] / cam.focal_px
                r[f"{col}-offset-px"] = rep["width_offset_px"]
    # every frame's true and detected boxes (None = missed), for the bias table and offline analysis
    r["boxes"] = {"time_s": list(times), "truth": [list(map(float, b)) for b in truth],
                  **{n: [None if b is None else [float(v) for v in b] for b in bs] for n, bs in variants}}
    return r


def width_bias(row: dict, variant: str) -> dict | None:
    """Mean signed box-width error of ``variant``'s boxes on one flight, in px and relative, and the RMS relative
    error (a bias the EKF cannot remove), or None without boxes."""
    pairs = np.array([(t[2] - t[0], b[2] - b[0]) for t, b in zip(row["boxes"]["truth"], row["boxes"][variant])
                      if b is not None]) if variant in row.get("boxes", {}) else np.zeros((0, 2))
    if not len(pairs):
        return None
    dpx = pairs[:, 1] - pairs[:, 0]
    rel = dpx / pairs[:, 0]
    return {"mean_px": float(dpx.mean()), "mean_rel": float(rel.mean()), "rms_rel": float(np.sqrt(np.mean(rel ** 2)))}


def evaluate_ranging(cfg: RangingConfig = RangingConfig(), backend: Backend | None = None, *, model: str = "",
                     progress=None) -> dict:
    """The report (schemas/range-eval.schema.json): a row per flight, the mean per range, the error per distance
    band per method (pooled over the flights), the detector's width bias and time per frame. ``progress``:
    ``progress(iterable, total=, desc=)`` around each flight's detection loop."""
    from dsops import __version__

    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    pooled: dict[str, list] = {}
    notes: list[str] = []
    rows = [evaluate_flight(f, cfg, backend, pooled, notes, progress) for f in cfg.flights]
    cols = columns(cfg, backend is not None)
    summary = {}
    for name in dict.fromkeys(f.range for f in cfg.flights):
        sub = [r for r in rows if r["range"] == name]
        summary[name] = {c: float(np.nanmean([r[c] for r in sub])) if any(np.isfinite(r[c]) for r in sub)
                         else float("nan") for c in cols}
    variants = [v for v in ("model", "zoom") if f"{v}-raw" in cols]
    bias = [{"range": r["range"], "focal_mm": r["focal_mm"], **{v: width_bias(r, v) for v in variants}}
            for r in rows if "boxes" in r]
    timing = {f"{v}_ms": float(np.mean(ms)) for v in variants if (ms := [r[f"{v}-ms"] for r in rows if f"{v}-ms" in r])}
    return jsonable({
        "kind": REPORT_KIND, "schema_version": REPORT_SCHEMA_VERSION, "dsops_version": __version__, "model": model,
        "backend": backend.kind if backend is not None else None, "config": cfg.to_dict(), "columns": cols,
        "rows": rows, "summary": summary, "paper": {k: v for k, v in PAPER.items() if k in summary},
        "bands": {c: range_error_stats(pooled.get(c, []), cfg.bands_m)["bands"] for c in cols},
        "width_bias": bias, "timing": {**timing, "threads": os.environ.get("OMP_NUM_THREADS", "all")},
        "notes": notes, "load_average": round(load, 2), "seconds": round(time.perf_counter() - t0, 2)})


def _pct(v) -> str:
    return f"{100 * (float('nan') if v is None else v):10.2f}%"


def table_lines(report: dict) -> list[str]:
    """The table benchmarks/ranging.py prints: per flight and per range mean, each method's mean relative error
    (the paper's figure last), then the detector's box-width bias per flight and its time per frame."""
    cfg, cols, rows = report["config"], report["columns"], report["rows"]
    with_model, with_zoom = "model-raw" in cols, "zoom-raw" in cols
    speeds = {}
    for f in cfg["flights"]:
        speeds.setdefault(f["range"], f["speed_m_s"] * cfg["speed_scale"])

    def paper(name):
        return f"   {100 * report['paper'][name]:.2f}%" if name in report["paper"] else "       -"

    lines = [f"ranging benchmark: mean relative error |d_real - d_mea| / d_real at {cfg['fps']:g} fps, flights at "
             + " and ".join(f"{v:g} m/s ({k})" for k, v in speeds.items())
             + f"; load average {report['load_average']:.1f}",
             f"{'range':8s} {'lens':>5s} {'covered':>12s} " + " ".join(f"{c:>11s}" for c in cols)
             + ("   hits" if with_model else "") + "   paper"]
    for r in rows:
        hits = f"  {r['model-hits']:3d}/{r['frames']}" if with_model else ""
        if with_zoom:
            hits += f" {r['zoom-hits']:3d}"
        lines.append(f"{r['range']:8s} {r['focal_mm']:4.0f}mm {r['d0']:5.2f}-{r['d1']:<5.0f}m "
                     + " ".join(_pct(r[c]) for c in cols) + hits + paper(r["range"]))
    for name, means in report["summary"].items():
        lines.append(f"{name:8s} {'mean':>5s} {'':>12s} " + " ".join(_pct(means[c]) for c in cols)
                     + ("        " if with_model else "") + paper(name))
    if with_model:
        lines.append("detector box widths against the truth, per flight: mean signed error in px and in % (a bias "
                     "the EKF cannot remove), and RMS %")
        for b in report["width_bias"]:
            cells = [f"{v} {s['mean_px']:+6.2f} px {100 * s['mean_rel']:+6.2f} % rms {100 * s['rms_rel']:5.2f} %"
                     for v in ("model", "zoom") if (s := b.get(v))]
            lines.append(f"  {b['range']:8s} {b['focal_mm']:4.0f}mm  " + "   ".join(cells))
        t = report["timing"]
        if "model_ms" in t:
            lines.append(f"detector time per frame ({report['backend']}, {t['threads']} threads): "
                         f"{t['model_ms']:.1f} ms" + (f"; with zoom refinement {t['zoom_ms']:.1f} ms"
                                                      if "zoom_ms" in t else ""))
    lines.append(f"({report['seconds']:.1f} s)")
    return lines


def plot_ranging(report: dict, path) -> None:
    """One PNG: each method's mean relative range error per band of true distance (pooled over the flights), and
    per flight for the whole-frame and refined boxes (EKF + size velocity) against the paper's figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(14, 4.8))
    edges = report["config"]["bands_m"]
    labels = [f"{lo:g}-{hi:g} m" for lo, hi in zip(edges[:-1], edges[1:])]
    for c in report["columns"]:
        at = {(b["from_m"], b["to_m"]): b["mean_rel_error"] for b in report["bands"][c]}
        ys = [at.get((lo, hi)) for lo, hi in zip(edges[:-1], edges[1:])]
        ys = [np.nan if y is None else 100 * y for y in ys]
        style = "-" if c.startswith(("model", "zoom")) else "--"
        ax[0].plot(range(len(labels)), ys, style, marker="o", ms=3, lw=1.2, label=c)
    ax[0].set_xticks(range(len(labels)), labels, fontsize=8)
    ax[0].set(xlabel="true distance", ylabel="mean relative range error (%)",
              title="per distance band, pooled over the flights")
    ax[0].legend(fontsize=7, ncol=2)
    rows = report["rows"]
    xs = np.arange(len(rows))
    shown = [c for c in ("sim-ekf-sv", "model-ekf-sv", "zoom-ekf-sv", "zoom-cal") if c in report["columns"]]
    width = 0.8 / max(len(shown), 1)
    for i, c in enumerate(shown):
        ax[1].bar(xs + (i - (len(shown) - 1) / 2) * width,
                  [np.nan if r.get(c) is None else 100 * r[c] for r in rows], width, label=c)
    for name, v in report["paper"].items():
        ax[1].axhline(100 * v, lw=0.8, ls=":", color="k")
        ax[1].annotate(f"paper {name}", (len(rows) - 0.5, 100 * v), fontsize=7, ha="right", va="bottom")
    ax[1].set_xticks(xs, [f"{r['range']}\n{r['focal_mm']:g} mm" for r in rows], fontsize=8)
    ax[1].set(ylabel="mean relative range error (%)", title="per flight")
    ax[1].legend(fontsize=7)
    fig.suptitle(f"ranging: {report['model'] or 'no model'} [{report['backend'] or '-'}]", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
