"""`dsops synth`: render synthetic drones with exact truth (VOC/YOLO + truth.json)."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, emit, merge_flags
from dsops.core.errors import UsageError

NAME = "synth"
HELP = "render synthetic drone images or frame sequences with exact boxes and distances"
DESCRIPTION = """Render synthetic drones (drone1, drone2, drone3, drone) through a pinhole camera on procedural
backgrounds. Writes images/, annotations/ (LabelImg VOC), labels/ (LabelImg YOLO + classes.txt) and truth.json
(exact box, depth, physical width, pose per object). Box width = W*f/(D*s) exactly with --pose fixed.

examples:
  dsops synth data/synth -n 500                        # 640x480 training images, all classes
  dsops synth data/seq --sequence axial --d0 2 --d1 50 --cls drone1 --camera synth --frames 120
  dsops synth data/synth --config synth.yaml --workers 2
"""


def add_arguments(p) -> None:
    p.add_argument("out", help="output folder (created)")
    p.add_argument("--config", help="YAML config (schemas/synth.schema.json); flags below override it")
    p.add_argument("-n", "--num-images", type=int, help="still images to render (default 200)")
    p.add_argument("--imgsz", help="image size WxH, e.g. 640x480 (default: the camera's resolution)")
    p.add_argument("--camera", help="camera profile name (synth, synth-vga) or camera YAML (default synth-vga)")
    p.add_argument("--focal-mm", type=float, help="override the lens focal length, mm")
    p.add_argument("--pixel-um", type=float, help="override the pixel pitch, µm")
    p.add_argument("--classes", help="comma-separated classes (default drone1,drone2,drone3,drone)")
    p.add_argument("--max-objects", type=int, help="max drones per image (default 3)")
    p.add_argument("--background-fraction", type=float, help="share of drone-free images (default 0.1)")
    p.add_argument("--pose", choices=("random", "fixed"), help="fixed: yaw 0 roll 0 (exact ranging truth)")
    p.add_argument("--distance", action="append", metavar="CLASS=MIN:MAX",
                   help="depth range of a class in metres (repeatable), e.g. drone2=0.5:5")
    p.add_argument("--width-px", metavar="MIN:MAX", help="box widths that set the other classes' depths (12:150)")
    p.add_argument("--formats", help="comma-separated: voc,yolo (default both)")
    p.add_argument("--seed", type=int)
    p.add_argument("--workers", type=int, default=1, help="worker processes (output is identical for any count)")
    p.add_argument("--preview", type=int, default=16, metavar="N",
                   help="contact sheet of the first N images with boxes -> OUT/preview.jpg (0: none; default 16)")
    g = p.add_argument_group("sequences (one drone per clip along a trajectory)")
    g.add_argument("--sequence", choices=("axial", "lateral", "random"), help="render clips instead of stills")
    g.add_argument("--clips", type=int, default=1)
    g.add_argument("--frames", type=int, default=60)
    g.add_argument("--fps", type=float, default=30.0)
    g.add_argument("--d0", type=float, default=5.0, help="start depth, m")
    g.add_argument("--d1", type=float, default=50.0, help="end depth, m")
    g.add_argument("--cls", default="drone1", help="class of the flown drone")
    add_json_flag(p)


def _pair(text: str, what: str, fix: str) -> list[float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise UsageError(f"{what} is not MIN:MAX", fix=fix) from None
    return [lo, hi]


def config_from_args(args):
    """Merge the YAML config and the flags into a SynthConfig (flags win)."""
    from dsops.core.schema import load_config
    from dsops.synth import SynthConfig

    d = merge_flags(load_config(args.config, "synth") if args.config else None, args,
                    ("num_images", "max_objects", "background_fraction", "pose", "seed"))
    if args.camera:
        d["camera"] = args.camera
    if args.imgsz:
        try:
            w, h = (int(v) for v in args.imgsz.lower().split("x"))
        except ValueError:
            raise UsageError(f"--imgsz {args.imgsz!r} is not WxH", fix="e.g. --imgsz 640x480") from None
        d["image_size"] = [w, h]
    if args.classes:
        d["classes"] = [c.strip() for c in args.classes.split(",") if c.strip()]
    if args.formats:
        d["formats"] = [f.strip() for f in args.formats.split(",") if f.strip()]
    if args.distance:
        d["distance"] = dict(d.get("distance") or {})
        for item in args.distance:
            name, _, rng = item.partition("=")
            d["distance"][name] = _pair(rng, f"--distance {item!r}", "e.g. --distance drone2=0.5:5")
    if args.width_px:
        d["width_px"] = _pair(args.width_px, f"--width-px {args.width_px!r}", "e.g. --width-px 12:150")
    if args.sequence:
        d["sequence"] = {"trajectory": args.sequence, "clips": args.clips, "frames": args.frames, "fps": args.fps,
                         "d0": args.d0, "d1": args.d1, "cls": args.cls}
        d.setdefault("classes", [args.cls])
    cfg = SynthConfig.from_dict(d, file=args.config)
    if args.focal_mm or args.pixel_um:
        from dataclasses import replace

        cam = replace(cfg.camera, focal_mm=args.focal_mm or cfg.camera.focal_mm,
                      pixel_um=args.pixel_um or cfg.camera.pixel_um)
        cfg = replace(cfg, camera=cam)
    if cfg.sequence is not None and cfg.sequence.cls not in cfg.classes:
        raise UsageError(f"sequence class {cfg.sequence.cls!r} is not in classes {list(cfg.classes)}",
                         fix=f"add it to --classes or pick --cls from {', '.join(cfg.classes)}")
    return cfg


def run(args) -> int:
    import time
    from pathlib import Path

    from dsops.synth import read_truth, render_dataset

    cfg = config_from_args(args)
    t0 = time.perf_counter()
    path = render_dataset(args.out, cfg, workers=max(1, args.workers), progress=not args.json)
    dt = time.perf_counter() - t0
    truth = read_truth(path)
    preview = None
    if args.preview > 0 and truth["images"]:
        from dsops.synth.preview import contact_sheet

        preview = contact_sheet(args.out, Path(args.out) / "preview.jpg", n=args.preview)
    n_img = len(truth["images"])
    n_obj = sum(len(r["objects"]) for r in truth["images"])
    per_cls = {c: 0 for c in cfg.classes}
    for r in truth["images"]:
        for o in r["objects"]:
            per_cls[o["cls"]] += 1
    doc = {"out": str(args.out), "truth": str(path), "images": n_img, "objects": n_obj, "per_class": per_cls,
           "camera": cfg.camera.to_dict(), "seconds": round(dt, 3), "images_per_s": round(n_img / max(dt, 1e-9), 1),
           "preview": str(preview) if preview else None}
    cam = cfg.camera
    emit(args, doc, f"wrote {n_img} images, {n_obj} drones ({', '.join(f'{k} {v}' for k, v in per_cls.items())}) "
                    f"to {args.out} in {dt:.1f} s ({doc['images_per_s']} img/s)\n"
                    f"camera {cam.name}: {cam.width}x{cam.height}, f {cam.focal_mm:g} mm, pitch {cam.pixel_um:g} µm "
                    f"(f/s = {cam.focal_px:.1f} px); truth: {path}" + (f"; preview: {preview}" if preview else ""))
    return 0
