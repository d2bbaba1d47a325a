"""Monocular ranging on synthetic renders with the `synth` camera (1920x1080, 2.9 um pitch), as in the paper's
Table 9: mean relative error |d_real - d_mea| / d_real per range and lens.

    .venv/bin/python benchmarks/ranging.py [--model runs/x/best.pt|model.onnx] [--refine] [--calibrate 8]
                                           [--speed-scale 1] [--json out.json]

The flights and the methods (truth, labelimg, yaw, sim-*, model-*, zoom-*, *-cal) are described in
dsops/deploy/ranging_eval.py, which measures them; this script prints its table. The same run is the range_eval
stage (schemas/stage-range-eval.schema.json); pipelines/ranging.yaml trains the detector of
benchmarks/results/ranging-synth.json and runs it:

    dsops run pipelines/ranging.yaml

The paper reports 4.18 % (0.5-5 m) and 2.40 % (2-50 m).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dsops.core.io import atomic_write_json  # noqa: E402
from dsops.deploy.ranging_eval import RangingConfig, evaluate_ranging, table_lines  # noqa: E402


def main(argv=None) -> int:
    d = RangingConfig()
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--fps", type=float, default=d.fps, help=f"camera frame rate (default {d.fps:g})")
    ap.add_argument("--speed-scale", type=float, default=d.speed_scale,
                    help="multiply the flight speeds (1 m/s near, 5 m/s far); larger = fewer frames")
    ap.add_argument("--model", help="detector (run folder, .pt or .onnx) for the model-* columns")
    ap.add_argument("--imgsz", type=int, help="detector input size (default: the model's)")
    ap.add_argument("--conf", type=float, default=d.conf)
    ap.add_argument("--refine", action="store_true", help="also the zoom-* columns (one more inference a frame)")
    ap.add_argument("--refine-fill", type=float, default=d.refine_fill)
    ap.add_argument("--refine-max-zoom", type=float, default=d.refine_max_zoom)
    ap.add_argument("--calibrate", type=int, default=d.calibrate, metavar="N",
                    help="also the *-cal columns: per lens, f/s fitted (dsops range calibrate) from N frames of a "
                         "separate flight at known distances, measured by the same detector (0: off)")
    ap.add_argument("--json", help="also write the report here (schemas/range-eval.schema.json)")
    args = ap.parse_args(argv)
    cfg = RangingConfig(fps=args.fps, speed_scale=args.speed_scale, conf=args.conf, imgsz=args.imgsz,
                        refine=args.refine, refine_fill=args.refine_fill, refine_max_zoom=args.refine_max_zoom,
                        calibrate=args.calibrate)
    backend, model = None, ""
    if args.model:
        from dsops.inference import load_backend, model_file

        backend, model = load_backend(args.model, args.imgsz), model_file(args.model).name
    report = evaluate_ranging(cfg, backend, model=model)
    for note in report["notes"]:
        print(f"note: {note}")
    print("\n".join(table_lines(report)))
    if args.json:
        atomic_write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
