"""INT8 recipes side by side: ΔmAP50 / ΔmAP50-95 of ORT INT8 and RKNN INT8 against FP32, per trained model, recipe
and calibration draw, with the worst case and the spread. This is the measurement behind the export defaults.

    .venv/bin/python benchmarks/int8_recipes.py \\
        --model qs-fp32-s0=work/quickstart/train/run:work/quickstart/split/manifest.jsonl \\
        --model qs-fp32-s1=RUN:MANIFEST --seeds 0 1 2 --recipes all-int8 head-float --out int8_recipes.json

Each (model, recipe, seed) is one real `dsops.export.export_int8` (20 validation images, the run's imgsz, its test
split) with the gate off; the table prints per model the mean, worst and spread (max - min) of ΔmAP50 over the
seeds (worst: the largest |Δ|). Recipes:
  all-int8     every node INT8 (the export recipe until this benchmark)
  head-float   the last conv of each box / class branch and what follows it in float
  silu-float   ORT: each SiLU in float between a float conv output and one rounding (RKNN fuses it anyway)
  default      what `dsops export int8` does now (head-float + silu-float)
  percentile   all-int8 with percentile calibration on ORT (99.999) and mmse on RKNN
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

RECIPES = {
    "all-int8": {"ort": {"keep_float": "none", "silu": "int8"}, "rknn": {"keep_float": "none"}},
    "head-float": {"ort": {"keep_float": "head", "silu": "int8"}, "rknn": {"keep_float": "head"}},
    "silu-float": {"ort": {"keep_float": "none", "silu": "float"}, "rknn": {"keep_float": "none"}},
    "default": {"ort": {}, "rknn": {}},
    "percentile": {"ort": {"keep_float": "none", "silu": "int8", "calibration": "percentile"},
                   "rknn": {"keep_float": "none", "algorithm": "mmse"}},
}
BACKENDS = {"ONNX INT8 (ORT QDQ)": "ort", "RKNN INT8 rk3588 (simulator)": "rknn"}


def run_one(run: Path, manifest: Path, recipe: str, seed: int, imgsz: int, rknn: bool, work: Path) -> dict:
    from dsops.export.config import ExportConfig
    from dsops.export.int8 import export_int8

    d = {"imgsz": imgsz, "calib": {"count": 20, "seed": seed}, "max_map50_drop": 100.0,
         "ort": dict(RECIPES[recipe]["ort"]), "rknn": {**RECIPES[recipe]["rknn"], "enabled": rknn}}
    t = time.monotonic()
    rep = export_int8(run, manifest, work, ExportConfig.from_dict(d), log=lambda *_: None)
    rows = {}
    for r in rep.manifest["results"][1:]:
        rows[BACKENDS.get(r["backend"], r["backend"])] = {"d50": r["d_mAP50"], "d5095": r["d_mAP50_95"],
                                                          "ci": r["d_mAP50_ci"], "min_cos": r["min_cosine"]}
    fp32 = rep.manifest["results"][0]
    return {"fp32": [fp32["mAP50"], fp32["mAP50_95"]], "backends": rows, "seconds": round(time.monotonic() - t, 1),
            "images": rep.manifest["evaluation"]["images"]}


def imgsz_of(run: Path) -> int:
    record = json.loads((Path(run) / "run.json").read_text())
    return int(record["config"]["imgsz"])


def summary(results: list[dict]) -> str:
    lines = ["| model | recipe | backend | ΔmAP50 per seed | mean | worst | spread | ΔmAP50-95 worst | 95 % interval "
             "(widest) |", "|---|---|---|---|---:|---:|---:|---:|---|"]
    keys = sorted({(r["model"], r["recipe"]) for r in results}, key=lambda k: (k[0], list(RECIPES).index(k[1])))
    for model, recipe in keys:
        rs = [r for r in results if r["model"] == model and r["recipe"] == recipe]
        for be in ("ort", "rknn"):
            got = [r["backends"][be] for r in rs if be in r["backends"]]
            if not got:
                continue
            d = [g["d50"] for g in got]
            widest = max((g["ci"] for g in got if g["ci"]), key=lambda c: c[1] - c[0], default=None)
            lines.append(f"| {model} | {recipe} | {be} | {' '.join(f'{x:+.2f}' for x in d)} | "
                         f"{statistics.mean(d):+.2f} | {max(d, key=abs):+.2f} | {max(d) - min(d):.2f} | "
                         f"{max((g['d5095'] for g in got), key=abs):+.2f} | "
                         + (f"{widest[0]:+.2f} .. {widest[1]:+.2f}" if widest else "-") + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", required=True, metavar="LABEL=RUN:MANIFEST")
    ap.add_argument("--recipes", nargs="+", default=["all-int8", "default"], choices=list(RECIPES))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--no-rknn", action="store_true", help="ORT only (no toolkit environment needed)")
    ap.add_argument("--out", type=Path, help="JSON with every run (appended to as runs finish)")
    args = ap.parse_args()
    models = []
    for spec in args.model:
        label, _, rest = spec.partition("=")
        run, _, manifest = rest.rpartition(":")
        if not (label and run and manifest):
            ap.error(f"--model {spec!r}: expected LABEL=RUN:MANIFEST")
        models.append((label, Path(run), Path(manifest)))
    results = json.loads(args.out.read_text()) if args.out and args.out.is_file() else []
    done = {(r["model"], r["recipe"], r["seed"]) for r in results}
    with tempfile.TemporaryDirectory(prefix="dsops-int8-recipes-") as tmp:
        for label, run, manifest in models:
            imgsz = imgsz_of(run)
            for recipe in args.recipes:
                for seed in args.seeds:
                    if (label, recipe, seed) in done:
                        continue
                    r = run_one(run, manifest, recipe, seed, imgsz, not args.no_rknn,
                                Path(tmp) / f"{label}-{recipe}-{seed}")
                    r.update(model=label, recipe=recipe, seed=seed)
                    results.append(r)
                    be = "  ".join(f"{k} {v['d50']:+.2f} [{v['ci'][0]:+.2f}, {v['ci'][1]:+.2f}] / {v['d5095']:+.2f}"
                                   for k, v in r["backends"].items())
                    print(f"{label} {recipe} seed {seed}: FP32 {r['fp32'][0]:.2f} / {r['fp32'][1]:.2f}  {be}  "
                          f"({r['seconds']} s, {r['images']} images)", flush=True)
                    if args.out:
                        args.out.write_text(json.dumps(results, indent=1))
    print()
    print(summary(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
