"""`dsops detect`: detect, track (EKF) and range drones on an image, a folder, a video or a camera."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, add_width_arg, emit, flags_given, parse_widths
from dsops.core.errors import UsageError

NAME = "detect"
HELP = "detect, track and range drones on images, folders, videos or a camera"
DESCRIPTION = """Run a detector (.pt checkpoint, .onnx FP32/INT8, or .rknn on the board) through the shared
post-processing, filter each target with the paper's EKF, and measure its distance D = W*f/(p*s) from the
filtered box width with a camera profile. Writes JSON Lines (one line per frame) or CSV (one row per object).

An object is a track measured in this frame (a detection matched to it). A track that missed its detection coasts
on the EKF's prediction for up to --max-misses frames; such predictions are counted but reported only with
--coast, or where the track is hidden behind another target (its prediction lies inside the box measured for
another track: a drone passing behind a nearer one; "hidden_by" names that track; --no-hidden leaves them out).
Both are marked "matched": false with "conf": null (the last detection's confidence is "last_conf") and the
distance noted as predicted. A detection overlapping a live track's box starts no second track.

examples:
  dsops detect clip.mp4 --model runs/adg/best.pt --camera synth --out dets.jsonl --save-video annotated.mp4
  dsops detect data/frames --model exports/adg/model-int8.onnx --camera cam.yaml --fps 25 --out dets.csv
  dsops detect 0 --model model.rknn --camera cam.yaml --out live.jsonl       # camera index 0
"""


def add_arguments(p) -> None:
    p.add_argument("source", help="image, folder of images, video file, or camera index (0, 1, ...)")
    p.add_argument("--model", required=True, help=".pt checkpoint, .onnx model, or .rknn model (on the board)")
    p.add_argument("--camera", help="camera profile (built-in name or YAML) for distances; none: no distances")
    add_width_arg(p)
    p.add_argument("--imgsz", type=int, help="network input size (default: the model's)")
    p.add_argument("--conf", type=float, default=0.25, help="confidence threshold (default 0.25)")
    p.add_argument("--iou", type=float, default=0.7, help="NMS IoU threshold (default 0.7)")
    p.add_argument("--no-track", action="store_true", help="report raw detections (no EKF, no track ids)")
    p.add_argument("--n-init", type=int, help="hits before a track is reported (default 3)")
    p.add_argument("--max-misses", type=int, help="missed frames a track coasts (default 15)")
    p.add_argument("--coast", action="store_true",
                   help="also report coasting tracks (EKF prediction, no detection this frame), marked "
                        "matched: false, conf null")
    p.add_argument("--no-hidden", action="store_true",
                   help="do not report tracks hidden behind another target's box (reported by default, marked "
                        "hidden_by, matched: false)")
    p.add_argument("--tracker", metavar="YAML", help="tracker + EKF noise config (schemas/tracker.schema.json); "
                                                     "the flags above override it")
    p.add_argument("--size-velocity", action="store_true",
                   help="EKF extension: constant-velocity box size (less range lag for approaching drones)")
    p.add_argument("--refine", action="store_true",
                   help="re-detect each small target on a zoomed crop around it (finer boxes, so better distances "
                        "far away; one more inference per target, at most --refine-max-targets)")
    p.add_argument("--refine-fill", type=float, default=0.3,
                   help="the box's share of the crop side (default 0.3)")
    p.add_argument("--refine-max-zoom", type=float, default=2.0,
                   help="most upsampling of a crop into the network input (default 2)")
    p.add_argument("--refine-max-targets", type=int, default=4, help="refined targets per frame (default 4)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of a folder of images (default 30)")
    p.add_argument("--out", help="detections file: .jsonl (default) or .csv")
    p.add_argument("--save-video", help="annotated mp4 (mp4v) of the frames")
    p.add_argument("--save-images", help="folder for annotated frames (JPEG)")
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    add_json_flag(p)


def run(args) -> int:
    import itertools
    import time
    from dataclasses import replace
    from pathlib import Path

    from dsops.core.progress import progress_bar
    from dsops.optics.camera import get_camera
    from dsops.deploy.detect import DetectConfig, RecordWriter, RunCounts, annotate, detect_stream, open_source
    from dsops.deploy.refine import RefineConfig
    from dsops.inference import load_backend
    from dsops.deploy.tracker import TrackerConfig

    camera = get_camera(args.camera) if args.camera else None
    tracker = TrackerConfig()
    if args.tracker:
        from dsops.core.schema import load_config

        tracker = TrackerConfig.from_dict(load_config(args.tracker, "tracker") or {})
    tracker = replace(tracker, **flags_given(args, ("n_init", "max_misses")))
    if args.size_velocity:
        tracker = replace(tracker, ekf=replace(tracker.ekf, size_velocity=True))
    cfg = DetectConfig(conf=args.conf, iou=args.iou, track=not args.no_track, tracker=tracker,
                       camera=camera, widths=parse_widths(args.width),
                       refine=RefineConfig(enabled=args.refine, fill=args.refine_fill, max_zoom=args.refine_max_zoom,
                                           max_targets=args.refine_max_targets), report_coasting=args.coast,
                       report_hidden=not args.no_hidden)
    backend = load_backend(args.model, args.imgsz)  # after every cheap check: loading a model takes seconds
    unknown = sorted(set(cfg.widths) - set(backend.names)) if backend.names else []
    if unknown:  # a typo, or the model of another dataset: its distances would silently never come
        raise UsageError(f"--width names {', '.join(unknown)}, a class the model does not detect",
                         file=str(args.model), fix=f"give the width of one of its classes: {', '.join(backend.names)}")
    src = open_source(args.source, fps=args.fps)
    frames = src.frames if args.max_frames is None else itertools.islice(src.frames, args.max_frames)
    total = src.count if args.max_frames is None else min(src.count or args.max_frames, args.max_frames)
    writer = RecordWriter(args.out) if args.out else None
    video = None
    img_dir = Path(args.save_images) if args.save_images else None
    if img_dir:
        img_dir.mkdir(parents=True, exist_ok=True)
    # keep each frame next to its record for drawing
    held = {}

    def tap(it):
        for fr in it:
            held["rgb"] = fr.rgb
            yield fr

    counts = RunCounts(tracked=cfg.track)
    lat = []
    t_start = time.perf_counter()
    bar = progress_bar(total=total, unit="frame", desc="detect", enabled=not args.json, leave=True)
    ok = False
    try:
        for rec in detect_stream(tap(frames), backend, cfg):
            counts.add(rec)
            lat.append(rec.latency_ms)
            fps = counts.frames / max(time.perf_counter() - t_start, 1e-9)
            bar.set_postfix(fps=f"{fps:.1f}", objects=len(rec.objects), refresh=False)
            bar.update()
            if writer:
                writer.write(rec)
            if args.save_video or img_dir:
                import cv2

                vis = annotate(held["rgb"], rec, fps)
                if args.save_video:
                    if video is None:
                        Path(args.save_video).parent.mkdir(parents=True, exist_ok=True)
                        video = cv2.VideoWriter(args.save_video, cv2.VideoWriter_fourcc(*"mp4v"), src.fps,
                                                (rec.width, rec.height))
                        if not video.isOpened():
                            raise UsageError("cannot open the video writer", file=args.save_video,
                                             fix="use an .mp4 path in a writable folder")
                    video.write(vis)
                if img_dir:
                    name = Path(rec.source.replace("#", "_")).stem + ".jpg"
                    cv2.imwrite(str(img_dir / name), vis)
        ok = True
    finally:
        bar.close()
        src.close()
        if writer:
            writer.close(ok)
        if video is not None:
            video.release()
    wall = time.perf_counter() - t_start
    doc = {"source": str(args.source), "model": str(args.model), "backend": backend.kind, **counts.to_dict(),
           "fps": round(counts.frames / max(wall, 1e-9), 2),
           "latency_ms_mean": round(sum(lat) / len(lat), 2) if lat else None, "out": args.out,
           "config": cfg.to_dict()}
    emit(args, doc, f"{counts.line()} at {doc['fps']} FPS [{backend.kind}]"
                    + (f"; wrote {args.out}" if args.out else ""))
    return 0
