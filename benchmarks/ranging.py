"""Monocular ranging on synthetic renders with the `synth` camera (1920x1080, 2.9 um pitch), as in the paper's
Table 9: mean relative error |d_real - d_mea| / d_real per range and lens.

    .venv/bin/python benchmarks/ranging.py [--model runs/x/best.pt|model.onnx] [--refine] [--calibrate 8]
                                           [--speed-scale 1] [--json out.json]

Settings: drone2 (0.15 m) flown along the optical axis at 0.5-5 m (1 m/s) behind a 12 mm lens; drone1 (0.62 m)
at 2-50 m (5 m/s) behind 12, 16, 25, 35 and 50 mm lenses, filmed at 30 fps (the near end starts where the
drone first fits in 90 % of the frame width; the covered range is printed). Measured from:
  truth          the exact rendered boxes (fixed pose): 0 by construction, a check of the pinhole chain
  labelimg       the boxes as LabelImg's VOC integers store them (what a hand-labelled truth gives)
  yaw            exact boxes of a drone at a random heading turning at up to 30 deg/s: the pose error that
                 similar triangles cannot see (the box width is not W f / (D s) unless the drone faces the camera)
  sim-raw/-ekf   truth + 3 % detector-like box noise, 10 % missed frames: raw boxes, the paper's EKF, and the
                 EKF with the size-velocity extension
  model-*        with --model: the detector's boxes (raw, EKF, EKF + size velocity), frames rendered and run
                 through the shared letterbox + post-processing
  zoom-*         with --model and --refine: the same detector, each box re-detected on a zoomed crop around
                 it (dsops.deploy.refine, `dsops detect --refine`)
  *-cal          with --calibrate N: the EKF + size-velocity boxes ranged with f/s fitted by `dsops range
                 calibrate` from N frames of another flight (other background, other seed) at known distances;
                 *-calo: f/s and a constant box-width offset (`dsops range calibrate --offset`)
The paper reports 4.18 % (0.5-5 m) and 2.40 % (2-50 m).

A detector for the model-* columns must see drones from ~17 px to ~580 px wide after the letterbox (1920x1080
frames shrink 3x at imgsz 640). The one measured in the README is ADG-YOLO trained at 640 on 2400 renders of this
camera for 11 epochs (~90 min on 2 CPU cores): the exact commands are in the header of
pipelines/train/ranging-synth640.yaml.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dsops.core.errors import DataError  # noqa: E402
from dsops.optics.camera import PROFILES  # noqa: E402
from dsops.optics.classes import CLASS_WIDTHS  # noqa: E402
from dsops.deploy.ekf import EKFConfig  # noqa: E402
from dsops.deploy.metrics import match_truth, mean_relative_error  # noqa: E402
from dsops.deploy.ranging import Measurement, Ranger, calibrate  # noqa: E402
from dsops.deploy.refine import RefineConfig, refine  # noqa: E402
from dsops.deploy.simulate import noisy  # noqa: E402
from dsops.deploy.tracker import Tracker, TrackerConfig  # noqa: E402
from dsops.synth import SequenceConfig, SynthConfig  # noqa: E402
from dsops.synth.dataset import render_clip  # noqa: E402

PAPER = {"0.5-5 m": 0.0418, "2-50 m": 0.0240}
NAMES = ("drone1", "drone2", "drone3", "drone")
SETTINGS = [("0.5-5 m", "drone2", 12.0, 0.5, 5.0)] + [("2-50 m", "drone1", f, 2.0, 50.0) for f in (12, 16, 25, 35, 50)]
SPEED = {"0.5-5 m": 1.0, "2-50 m": 5.0}  # m/s along the axis: a walking-pace approach, a cruising drone


def clip(cls, focal, d0, d1, speed, fps, seed, yaw=False, render=True, frames=None):
    cam = PROFILES["synth"].with_lens(focal)
    d0 = max(d0, CLASS_WIDTHS[cls] * cam.focal_px / (0.9 * cam.width))  # the drone must fit in the frame
    frames = frames or max(2, int(round((d1 - d0) / speed * fps)) + 1)
    seq = SequenceConfig(clips=1, frames=frames, fps=fps, trajectory="axial", d0=d0, d1=d1, cls=cls)
    cfg = SynthConfig(camera=cam, classes=NAMES, pose="random" if yaw else "fixed", elevation_deg=(10.0, 10.0),
                      roll_deg=0.0, sequence=seq, seed=seed, noise_max=3.0)
    out = []
    for f, t, img, objs, _ in render_clip(cfg, 0, draw=render):
        out.append((t, img, objs[0]))
    return cam, d0, out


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


def detect_variants(backend, zoom, img, truth_xyxy, cls_id, conf):
    """{variant: (matched box or None, seconds)}: the whole-frame pass ("model") and, with ``zoom``, the same
    pass plus refinement ("zoom", timed from the start of the whole-frame pass)."""
    t0 = time.perf_counter()
    d = backend.detect(img, conf=conf)
    out = {"model": (pick(d, cls_id, truth_xyxy), time.perf_counter() - t0)}
    if zoom is not None:
        dz = refine(img, d, backend, zoom, conf=conf)
        out["zoom"] = (pick(dz, cls_id, truth_xyxy), time.perf_counter() - t0)
    return out


def calibration_boxes(backend, zoom, cls, focal, d0, d1, n, seed, conf, cls_id):
    """A separate 'tape-measured' flight: n frames evenly spaced over the range, another background and drone
    instance (seed); per variant a list of (true distance, detected box or None)."""
    _, _, frames = clip(cls, focal, d0, d1, 1.0, 30.0, seed=seed, frames=n)
    out = {}
    for _, img, o in frames:
        for name, (box, _) in detect_variants(backend, zoom, img, o.box.xyxy, cls_id, conf).items():
            out.setdefault(name, []).append((o.distance_m, box))
    return out


def errors(ranger, cls_id, real, boxes):
    pairs = [(d, ranger.measure(b, cls_id).distance_m) for d, b in zip(real, boxes) if b is not None]
    return mean_relative_error(*zip(*pairs)) if pairs else float("nan"), len(pairs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fps", type=float, default=30.0, help="camera frame rate (default 30)")
    ap.add_argument("--speed-scale", type=float, default=1.0,
                    help="multiply the flight speeds (1 m/s near, 5 m/s far); larger = fewer frames")
    ap.add_argument("--model", help="detector (.pt or .onnx) for the model-* columns")
    ap.add_argument("--imgsz", type=int, help="detector input size (default: the model's)")
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--refine", action="store_true", help="also the zoom-* columns (one more inference a frame)")
    ap.add_argument("--refine-fill", type=float, default=RefineConfig.fill)
    ap.add_argument("--refine-max-zoom", type=float, default=RefineConfig.max_zoom)
    ap.add_argument("--calibrate", type=int, default=0, metavar="N",
                    help="also the *-cal columns: per lens, f/s fitted (dsops range calibrate) from N frames of a "
                         "separate flight at known distances, measured by the same detector (0: off)")
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args(argv)
    backend = None
    if args.model:
        from dsops.inference import load_backend

        backend = load_backend(args.model, args.imgsz)
    zoom = RefineConfig(enabled=True, fill=args.refine_fill, max_zoom=args.refine_max_zoom) if args.refine else None
    rows = []
    t0 = time.perf_counter()
    for k, (rng_name, cls, focal, d0, d1) in enumerate(SETTINGS):
        speed = SPEED[rng_name] * args.speed_scale
        cam, d0_eff, frames = clip(cls, focal, d0, d1, speed, args.fps, seed=k, render=backend is not None)
        ranger = Ranger(cam, NAMES)
        cid = NAMES.index(cls)
        times = [t for t, _, _ in frames]
        real = np.array([o.distance_m for _, _, o in frames])
        truth = [o.box.xyxy for _, _, o in frames]
        r = {"range": rng_name, "class": cls, "focal_mm": focal, "d0": round(d0_eff, 3), "d1": d1,
             "frames": len(frames), "speed_m_s": speed}
        r["truth"], _ = errors(ranger, cid, real, truth)
        vocint = [(max(1, round(b[0])), b[1], round(b[2]), b[3]) for b in truth]
        r["labelimg"], _ = errors(ranger, cid, real, vocint)
        _, _, yawed = clip(cls, focal, d0, d1, speed, args.fps, seed=k, yaw=True, render=False)
        yaw_real = np.array([o.distance_m for _, _, o in yawed])
        r["yaw"], _ = errors(ranger, cid, yaw_real, [o.box.xyxy for _, _, o in yawed])
        sim = noisy(np.random.default_rng(100 + k), np.array(truth), pos_frac=0.03, size_frac=0.03, drop=0.1)
        r["sim-raw"], _ = errors(ranger, cid, real, sim)
        r["sim-ekf"], _ = errors(ranger, cid, real, track_widths(times, sim, EKFConfig()))
        r["sim-ekf-sv"], _ = errors(ranger, cid, real, track_widths(times, sim, EKFConfig(size_velocity=True)))
        if backend is not None and cls not in backend.names:
            print(f"note: the model has no class {cls!r} (its classes: {backend.names}): no model columns for "
                  f"{rng_name} at {focal:g} mm")
            for name in ("model", "zoom"):
                r.update({f"{name}-raw": float("nan"), f"{name}-hits": 0, f"{name}-ekf": float("nan"),
                          f"{name}-ekf-sv": float("nan"), f"{name}-cal": float("nan"),
                          f"{name}-calo": float("nan")})
        elif backend is not None:
            model_cid = list(backend.names).index(cls)
            found, spent = {}, {}
            for (_, img, o) in frames:
                for name, (box, sec) in detect_variants(backend, zoom, img, o.box.xyxy, model_cid, args.conf).items():
                    found.setdefault(name, []).append(box)
                    spent[name] = spent.get(name, 0.0) + sec
            r.update({f"{k}-ms": 1e3 * v / len(frames) for k, v in spent.items()})
            variants = list(found.items())
            if args.calibrate:
                cal = calibration_boxes(backend, zoom, cls, focal, d0, d1, args.calibrate, seed=1000 + k,
                                        conf=args.conf, cls_id=model_cid)
            for name, boxes in variants:
                r[f"{name}-raw"], r[f"{name}-hits"] = errors(ranger, cid, real, boxes)
                r[f"{name}-ekf"], _ = errors(ranger, cid, real, track_widths(times, boxes, EKFConfig()))
                sv = track_widths(times, boxes, EKFConfig(size_velocity=True))
                r[f"{name}-ekf-sv"], _ = errors(ranger, cid, real, sv)
                if args.calibrate:
                    ms = [Measurement(cls, float(b[2] - b[0]), d) for d, b in cal[name] if b is not None]
                    for col, offset in ((f"{name}-cal", False), (f"{name}-calo", True)):
                        try:
                            cam_cal, rep = calibrate(ms, cam, offset=offset)
                        except DataError as e:
                            print(f"note: no {col} at {focal:g} mm: {e} ({len(ms)} of {args.calibrate} frames found)")
                            r[col] = float("nan")
                            continue
                        r[col], _ = errors(Ranger(cam_cal, NAMES), cid, real, sv)
                        r[f"{col}-focal"] = rep["calibrated_focal_px"] / cam.focal_px
                        r[f"{col}-offset-px"] = rep["width_offset_px"]
            # every frame's true and detected boxes (None = missed), for the bias table below and offline analysis
            r["boxes"] = {"time_s": list(times), "truth": [list(map(float, b)) for b in truth],
                          **{n: [None if b is None else [float(v) for v in b] for b in bs] for n, bs in variants}}
        rows.append(r)
    cols = ["truth", "labelimg", "yaw", "sim-raw", "sim-ekf", "sim-ekf-sv"] + \
           (["model-raw", "model-ekf", "model-ekf-sv"] if backend else []) + \
           (["zoom-raw", "zoom-ekf", "zoom-ekf-sv"] if backend and zoom else [])
    if backend and args.calibrate:
        cols += ["model-cal", "model-calo"] + (["zoom-cal", "zoom-calo"] if zoom else [])
    print(f"ranging benchmark: mean relative error |d_real - d_mea| / d_real at {args.fps:g} fps, flights at "
          f"{SPEED['0.5-5 m'] * args.speed_scale:g} m/s (0.5-5 m) and {SPEED['2-50 m'] * args.speed_scale:g} m/s "
          f"(2-50 m); load average {os.getloadavg()[0]:.1f}")
    print(f"{'range':8s} {'lens':>5s} {'covered':>12s} " + " ".join(f"{c:>11s}" for c in cols) +
          ("   hits" if backend else "") + "   paper")
    for r in rows:
        cells = " ".join(f"{100 * r[c]:10.2f}%" for c in cols)
        hits = f"  {r['model-hits']:3d}/{r['frames']}" if backend else ""
        if zoom is not None:
            hits += f" {r['zoom-hits']:3d}"
        print(f"{r['range']:8s} {r['focal_mm']:4.0f}mm {r['d0']:5.2f}-{r['d1']:<5.0f}m {cells}{hits}"
              f"   {100 * PAPER[r['range']]:.2f}%")
    summary = {}
    for name in PAPER:
        sub = [r for r in rows if r["range"] == name]
        summary[name] = {c: float(np.nanmean([r[c] for r in sub])) if any(np.isfinite(r[c]) for r in sub)
                         else float("nan") for c in cols}
        print(f"{name:8s} {'mean':>5s} {'':>12s} " + " ".join(f"{100 * summary[name][c]:10.2f}%" for c in cols) +
              ("        " if backend else "") + f"   {100 * PAPER[name]:.2f}%")
    if backend is not None:
        print("detector box widths against the truth, per flight: mean signed error in px and in % (a bias the "
              "EKF cannot remove), and RMS %")
        for r in rows:
            if "boxes" not in r:
                continue
            cells = []
            for name in ["model"] + (["zoom"] if zoom else []):
                pairs = np.array([(t[2] - t[0], b[2] - b[0]) for t, b in zip(r["boxes"]["truth"], r["boxes"][name])
                                  if b is not None])
                if not len(pairs):
                    continue
                dpx = pairs[:, 1] - pairs[:, 0]
                rel = dpx / pairs[:, 0]
                rms = 100 * np.sqrt(np.mean(rel ** 2))
                cells.append(f"{name} {dpx.mean():+6.2f} px {100 * rel.mean():+6.2f} % rms {rms:5.2f} %")
            print(f"  {r['range']:8s} {r['focal_mm']:4.0f}mm  " + "   ".join(cells))
        ms = {k: np.mean([r[f"{k}-ms"] for r in rows if f"{k}-ms" in r]) for k in ("model", "zoom")}
        print(f"detector time per frame ({backend.kind}, {os.environ.get('OMP_NUM_THREADS', 'all')} threads): "
              f"{ms['model']:.1f} ms" + (f"; with zoom refinement {ms['zoom']:.1f} ms" if zoom else ""))
    print(f"({time.perf_counter() - t0:.1f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "summary": summary, "paper": PAPER}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
