"""`dsops range`: similar-triangle monocular ranging: calibrate a camera profile, estimate a distance."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, add_width_arg, emit, parse_widths
from dsops.core.errors import DataError, UsageError

NAME = "range"
HELP = "monocular ranging: calibrate f/s from frames at known distances, or estimate one distance"
DESCRIPTION = """D = W * f / (p * s): W the class's physical width, f the focal length (mm), s the pixel pitch
(mm/px), p the box width (px).

  dsops range calibrate --camera cam.yaml --measurements tape.csv [--model best.pt] [--offset] [--per-class]
                        [--out new.yaml]
      tape.csv columns: cls,distance_m,width_px  or  image,distance_m[,cls] (boxes detected with --model)
  dsops range estimate --camera synth --cls drone1 --width-px 120
  dsops range classes                                    # the width table and its sources
"""


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="range_cmd", metavar="ACTION", required=True)
    c = sub.add_parser("calibrate", help="fit the effective f/s (and per-class corrections) into a camera profile")
    c.add_argument("--camera", required=True, help="camera profile to start from (name or YAML)")
    c.add_argument("--measurements", required=True, help="CSV or YAML (schemas/range-measurements.schema.json)")
    c.add_argument("--model", help="detector for rows that give an image instead of width_px")
    c.add_argument("--per-class", action="store_true", help="also fit a multiplicative correction per class")
    c.add_argument("--offset", action="store_true",
                   help="also fit a constant pixel offset of the box width (a detector whose boxes are a few pixels "
                        "too tight or too loose); needs frames near and far")
    add_width_arg(c)
    c.add_argument("--out", help="where to write the calibrated profile (default: overwrite --camera if a file)")
    add_json_flag(c)
    e = sub.add_parser("estimate", help="distance of one box width")
    e.add_argument("--camera", required=True)
    e.add_argument("--cls", required=True)
    e.add_argument("--width-px", type=float, required=True)
    add_width_arg(e)
    add_json_flag(e)
    t = sub.add_parser("classes", help="print the class width table")
    add_json_flag(t)


def _read_rows(path):
    import csv
    from pathlib import Path

    from dsops.core.schema import load_config, validate

    path = Path(path)
    if not path.is_file():
        raise UsageError("measurements file not found", file=str(path))
    if path.suffix.lower() in (".yaml", ".yml"):
        return load_config(path, "range-measurements")
    with open(path, encoding="utf-8", newline="") as f:
        rows = []
        for row in csv.DictReader(f):
            r = {k.strip(): v.strip() for k, v in row.items() if k and v is not None and v.strip() != ""}
            for k in ("distance_m", "width_px"):
                if k in r:
                    try:
                        r[k] = float(r[k])
                    except ValueError:
                        raise DataError(f"{k} {r[k]!r} is not a number", file=str(path), line=len(rows) + 2) from None
            rows.append(r)
    validate(rows, "range-measurements", file=path)
    return rows


def _measurements(rows, base, model, imgsz=None):
    from pathlib import Path

    from dsops.deploy.ranging import Measurement

    backend = None
    out = []
    for i, r in enumerate(rows):
        if "width_px" in r:
            out.append(Measurement(r["cls"], float(r["width_px"]), float(r["distance_m"])))
            continue
        if model is None:
            raise UsageError(f"row {i + 1} gives an image, not width_px", fix="pass --model to detect the drone")
        if backend is None:
            from dsops.inference import load_backend

            backend = load_backend(model, imgsz)
        from dsops.core.image import read_image

        img_path = Path(base) / r["image"]
        dets = backend.detect(read_image(img_path), conf=0.1)
        names = backend.names
        idx = [k for k in range(len(dets)) if "cls" not in r or names[int(dets.cls[k])] == r["cls"]]
        if not idx:
            raise DataError(f"no {r.get('cls', 'drone')} detected", file=str(img_path),
                            fix="check the image, or give width_px for this row")
        k = max(idx, key=lambda j: dets.conf[j])
        x1, _, x2, _ = dets.xyxy[k]
        out.append(Measurement(names[int(dets.cls[k])], float(x2 - x1), float(r["distance_m"])))
    return out


def run(args) -> int:
    from pathlib import Path

    from dsops.optics.camera import PROFILES, get_camera, save_camera
    from dsops.optics.classes import CLASS_TABLE
    from dsops.deploy.ranging import Ranger, calibrate, class_widths

    if args.range_cmd == "classes":
        rows = [{"name": c.name, "width_m": c.width_m, "source": c.source} for c in CLASS_TABLE]
        emit(args, {"classes": rows}, "\n".join(
            f"{r['name']:8s} {('%.3f m' % r['width_m']) if r['width_m'] else 'unknown':>9s}  {r['source']}"
            for r in rows))
        return 0
    camera = get_camera(args.camera)
    widths = parse_widths(args.width)
    if args.range_cmd == "estimate":
        res = Ranger(camera, [args.cls], widths).measure([0.0, 0.0, args.width_px, 1.0], 0)
        doc = {"cls": args.cls, "width_px": args.width_px, "distance_m": res.distance_m, "reason": res.reason,
               "focal_px": camera.focal_px}
        emit(args, doc, f"{res.distance_m:.3f} m" if res.distance_m is not None else f"no distance: {res.reason}")
        return 0 if res.distance_m is not None else 1
    rows = _read_rows(args.measurements)
    ms = _measurements(rows, Path(args.measurements).parent, args.model)
    new, rep = calibrate(ms, camera, class_widths(widths), per_class=args.per_class, offset=args.offset)
    out = args.out or (None if args.camera in PROFILES else args.camera)
    if out is None:
        raise UsageError(f"--camera {args.camera!r} is a built-in profile",
                         fix="give --out PATH for the calibrated one")
    save_camera(new, out)
    rep["out"] = str(out)
    corr = ", ".join(f"{k} x{v:.4f}" for k, v in rep["class_correction"].items())
    emit(args, rep, f"f/s {rep['nominal_focal_px']:.1f} -> {rep['calibrated_focal_px']:.1f} px from "
                    f"{rep['measurements']} frames ({rep['skipped']} skipped)"
                    + (f", box widths {rep['width_offset_px']:+.2f} px" if args.offset else "") + "; mean relative error "
                    f"{100 * rep['mean_rel_error_before']:.2f} % -> {100 * rep['mean_rel_error_after']:.2f} %"
                    + (f"; per-class: {corr}" if corr else "") + f"; wrote {out}")
    return 0
