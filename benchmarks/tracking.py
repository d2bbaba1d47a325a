"""EKF tracking quality on synthetic flights: RMS centre error, frame-to-frame jitter and id switches, raw
detections vs the paper's EKF (and the size-velocity extension), plus a Q/R grid that re-derives the defaults.

    .venv/bin/python benchmarks/tracking.py [--seeds 10] [--tune] [--model best.pt|model.onnx --clips 3]

single   one drone weaving and receding at 30 fps; detections = truth + 5 % box noise, 15 % missed frames
         (dsops.deploy.simulate); error and jitter scored on frames that have a detection
crossing three drones of one class on crossing paths, 5 % misses: id switches (CLEAR-MOT IDSW) per matcher
flights  the exact truth of rendered flights (the axial 3 -> 30 m clip; two drones crossing at 8 m and 11 m), a
         detector that misses frames and adds a second box on part of the drone: what `dsops detect` reports
         (measured tracks and those hidden behind another's box; with --coast every coasting one), tracks per
         drone, found / extra objects per true object (IoU >= 0.3), id switches
rendered with --model: synthetic "random" trajectory clips (dsops synth sequences) run through the detector
"""
from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dsops.deploy.ekf import EKFConfig  # noqa: E402
from dsops.deploy.metrics import TrackMatch, match_truth, series_error  # noqa: E402
from dsops.deploy.simulate import (crossing_pass, flight_boxes, noisy, smooth_path, weaving_lanes,  # noqa: E402
                                   with_second_boxes)
from dsops.deploy.tracker import Tracker, TrackerConfig  # noqa: E402

FPS = 30.0


def single(seed: int, cfg: TrackerConfig, frames: int = 300):
    rng = np.random.default_rng(seed)
    truth = smooth_path(rng, frames, FPS)
    dets = noisy(rng, truth, pos_frac=0.05, size_frac=0.05, drop=0.15)
    return score_single(truth, dets, cfg)


def score_single(truth, dets, cfg):
    tr = Tracker(cfg)
    est = []
    for f, d in enumerate(dets):
        outs = tr.update(f / FPS, [] if d is None else [d], [] if d is None else [0])
        est.append(max(outs, key=lambda o: (o.matched, -o.id)).xyxy if outs else None)
    on_det = [e if d is not None else None for e, d in zip(est, dets)]
    return series_error(dets, truth), series_error(on_det, truth)


def crossing(seed: int, cfg: TrackerConfig, frames: int = 240):
    rng = np.random.default_rng(seed)
    truths = weaving_lanes(rng, frames, FPS)
    dets = [noisy(rng, tb, pos_frac=0.04, size_frac=0.04, drop=0.05) for tb in truths]
    tr, m = Tracker(cfg), TrackMatch()
    for f in range(frames):
        boxes = [d[f] for d in dets if d[f] is not None]
        outs = tr.update(f / FPS, boxes, [0] * len(boxes))
        m.update([tb[f] for tb in truths], [o.xyxy for o in outs], [o.id for o in outs])
    return m.id_switches, m.tracks


def flight(truths: np.ndarray, seed: int, drop: float, second: float, coast: bool) -> dict:
    """One run over ``truths`` (T, K, 4): counts of what is reported, tracks, found / extra per true box, IDSW."""
    rng = np.random.default_rng(seed)
    dets = [with_second_boxes(rng, noisy(rng, truths[:, k], pos_frac=0.05, size_frac=0.05, drop=drop), p=second)
            for k in range(truths.shape[1])]
    tr, m = Tracker(TrackerConfig()), TrackMatch()
    shown = measured = coasting = hidden = found = 0
    ids = set()
    for f in range(len(truths)):
        boxes = np.concatenate([d[f] for d in dets])
        outs = tr.update(f / FPS, boxes, [0] * len(boxes))
        coasting += sum(not o.matched for o in outs)
        outs = [o for o in outs if o.matched or coast or o.hidden_by is not None]
        shown += len(outs)
        hidden += sum(o.hidden_by is not None for o in outs)
        measured += sum(o.matched for o in outs)
        ids |= {o.id for o in outs}
        found += len(m.update(truths[f], [o.xyxy for o in outs], [o.id for o in outs]))
    n = truths.shape[0] * truths.shape[1]
    return {"reported": shown, "measured": measured, "coasting": coasting, "hidden": hidden, "tracks": len(ids),
            "found": found / n,
            "extra": (shown - found) / n, "idsw": m.id_switches}


def rendered(backend, clips: int, cfg: TrackerConfig):
    from dsops.synth import PROFILES, SequenceConfig, SynthConfig
    from dsops.synth.dataset import render_clip

    out = []
    for c in range(clips):
        cls = ("drone1", "drone2", "drone3")[c % 3]
        d = {"drone1": (8, 40), "drone2": (2, 10), "drone3": (4, 20)}[cls]
        seq = SequenceConfig(clips=1, frames=150, fps=FPS, trajectory="random", d0=d[0], d1=d[1], cls=cls)
        scfg = SynthConfig(camera=PROFILES["synth-vga"], classes=tuple(backend.names), sequence=seq, seed=c)
        truth, dets = [], []
        cid = list(backend.names).index(cls)
        for _, _, img, objs, _ in render_clip(scfg, c):
            truth.append(objs[0].box.xyxy)
            det = backend.detect(img, conf=0.25)
            keep = [i for i in range(len(det)) if int(det.cls[i]) == cid]
            pairs = match_truth(np.array([objs[0].box.xyxy]), det.xyxy[keep], iou_min=0.3)
            dets.append(det.xyxy[keep][pairs[0][1]] if pairs else None)
        out.append(score_single(np.array(truth), dets, cfg))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--tune", action="store_true", help="grid over q_acc and r_pos (slow: ~1 min)")
    ap.add_argument("--model", help="detector for the rendered-clip part")
    ap.add_argument("--clips", type=int, default=3)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(f"tracking benchmark, {args.seeds} seeds, load average {os.getloadavg()[0]:.1f}")
    variants = {"paper EKF": TrackerConfig(), "EKF + size velocity": TrackerConfig(ekf=EKFConfig(size_velocity=True))}
    for name, cfg in variants.items():
        res = [single(s, cfg) for s in range(args.seeds)]
        raw_rms, raw_jit = np.mean([r.rms_px for r, _ in res]), np.mean([r.jitter_px for r, _ in res])
        f_rms, f_jit = np.mean([f.rms_px for _, f in res]), np.mean([f.jitter_px for _, f in res])
        worst = max(f.rms_px / r.rms_px for r, f in res)
        print(f"single   {name:20s} RMS {raw_rms:5.2f} -> {f_rms:5.2f} px ({100 * (1 - f_rms / raw_rms):4.1f} % lower, "
              f"worst seed {100 * (1 - worst):4.1f} %); jitter {raw_jit:5.2f} -> {f_jit:5.2f} px "
              f"({100 * (1 - f_jit / raw_jit):4.1f} % lower)")
    for match in ("mahalanobis", "iou"):
        res = [crossing(s, TrackerConfig(match=match)) for s in range(args.seeds)]
        print(f"crossing {match:20s} id switches {sum(r[0] for r in res)} over {args.seeds} runs of 3 drones; "
              f"ids used {np.mean([r[1] for r in res]):.1f} per run (3 ideal)")
    scenarios = {"axial 3->30 m": (flight_boxes("axial", 3.0, 30.0)[:, None], 0.2, 0.9),
                 "crossing 8/11 m": (crossing_pass(90, 8.0, 11.0), 0.1, 0.3)}
    for name, (truths, drop, second) in scenarios.items():
        print(f"flights  {name}: {truths.shape[0]} frames x {truths.shape[1]} drones, {drop:.0%} missed, "
              f"{second:.0%} second boxes (means over seeds)")
        for coast in (False, True):
            res = [flight(truths, s, drop, second, coast) for s in range(args.seeds)]
            m = {k: np.mean([r[k] for r in res]) for k in res[0]}
            print(f"         {'--coast' if coast else 'default':8s} reported {m['reported']:6.1f} (measured "
                  f"{m['measured']:5.1f}; coasting {m['coasting']:5.1f}, hidden {m['hidden']:4.1f})  tracks {m['tracks']:.1f} (most "
                  f"{max(r['tracks'] for r in res)})  found {100 * m['found']:5.1f} %  extra/true {m['extra']:.3f}  "
                  f"id switches {sum(r['idsw'] for r in res)}")
    if args.tune:
        print("grid (mean over seeds, filtered / raw): q_acc r_pos -> RMS ratio, jitter ratio")
        for qa, rp in itertools.product([1, 2, 4, 8], [0.04, 0.06, 0.08]):
            cfg = TrackerConfig(ekf=EKFConfig(q_acc=qa, r_pos=rp, r_size=rp))
            res = [single(s, cfg) for s in range(args.seeds)]
            print(f"  {qa:4g} {rp:5.2f} -> {np.mean([f.rms_px / r.rms_px for r, f in res]):.3f} "
                  f"{np.mean([f.jitter_px / r.jitter_px for r, f in res]):.3f}")
    if args.model:
        from dsops.inference import load_backend

        backend = load_backend(args.model)
        for name, cfg in variants.items():
            res = rendered(backend, args.clips, cfg)
            print(f"rendered {name:20s} " + "; ".join(
                f"RMS {r.rms_px:.2f}->{f.rms_px:.2f} jitter {r.jitter_px:.2f}->{f.jitter_px:.2f} ({r.frames} dets)"
                for r, f in res))
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
