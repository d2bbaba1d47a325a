"""INT8 recipes side by side: ΔmAP50 / ΔmAP50-95 of ORT INT8 and RKNN INT8 against FP32, per trained model, recipe
and calibration draw, with the worst case and the spread. This is the measurement behind the export defaults.

    .venv/bin/python benchmarks/int8_recipes.py \\
        --model qs-fp32-s0=work/quickstart/train/run:work/quickstart/split/manifest.jsonl \\
        --model qs-fp32-s1=RUN:MANIFEST --seeds 0 1 2 --recipes all-int8 head-float --out int8_recipes.json

Each (model, recipe, seed) is one real `dsops.export.export_int8` (20 validation images, the run's imgsz, its test
split) with the gate off; the table prints per model the mean, worst and spread (max - min) of ΔmAP50 over the
seeds (worst: the largest |Δ|). `--more-test M.jsonl` adds M's images to every model's test split (frames rendered
like the model's own, with another synth seed): a narrower interval, the same calibration draw (that comes from the
validation split alone). `--no-ort` / `--no-rknn` measure one backend; a later run adds the other to the rows.
Recipes:
  all-int8     every node INT8 (the export recipe until this benchmark)
  head-float   the last conv of each box / class branch and what follows it in float
  silu-float   ORT: each SiLU in float between a float conv output and one rounding (RKNN fuses it anyway)
  default      the export recipe (head-float + silu-float)
  percentile   all-int8 with percentile calibration on ORT (99.999) and mmse on RKNN
  default-percentile / default-entropy
               the default recipe with ORT's percentile / entropy calibration (RKNN: mmse / kl_divergence)
  default-stratified
               the default recipe on a stratified calibration draw (classes, box sizes, brightness): what
               `dsops export int8` does since 2026-12-18
Every other recipe calibrates on a seeded random draw, the export default until 2026-12-18, so the rows stored before
then keep their meaning ("default" is the default recipe on that draw).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from dsops.core.io import atomic_write_json

RECIPES = {
    "all-int8": {"ort": {"keep_float": "none", "silu": "int8"}, "rknn": {"keep_float": "none"}},
    "head-float": {"ort": {"keep_float": "head", "silu": "int8"}, "rknn": {"keep_float": "head"}},
    "silu-float": {"ort": {"keep_float": "none", "silu": "float"}, "rknn": {"keep_float": "none"}},
    "default": {"ort": {}, "rknn": {}},
    "percentile": {"ort": {"keep_float": "none", "silu": "int8", "calibration": "percentile"},
                   "rknn": {"keep_float": "none", "algorithm": "mmse"}},
    "default-percentile": {"ort": {"calibration": "percentile"}, "rknn": {"algorithm": "mmse"}},
    "default-entropy": {"ort": {"calibration": "entropy"}, "rknn": {"algorithm": "kl_divergence"}},
    "default-stratified": {"ort": {}, "rknn": {}, "calib": {"strategy": "stratified"}},
}
BACKENDS = {"ONNX INT8 (ORT QDQ)": "ort", "RKNN INT8 rk3588 (simulator)": "rknn"}


def run_one(run: Path, manifest: Path, recipe: str, seed: int, imgsz: int, backends: set[str], work: Path) -> dict:
    from dsops.export.config import ExportConfig
    from dsops.export.int8 import export_int8

    d = {"imgsz": imgsz, "calib": {"count": 20, "seed": seed, "strategy": "random", **RECIPES[recipe].get("calib", {})},
         "max_map50_drop": 100.0,
         "ort": {**RECIPES[recipe]["ort"], "enabled": "ort" in backends},
         "rknn": {**RECIPES[recipe]["rknn"], "enabled": "rknn" in backends}}
    t = time.monotonic()
    rep = export_int8(run, manifest, work, ExportConfig.from_dict(d), log=lambda *_: None)
    rows = {}
    for r in rep.manifest["results"][1:]:
        rows[BACKENDS.get(r["backend"], r["backend"])] = {"d50": r["d_mAP50"], "d5095": r["d_mAP50_95"],
                                                          "ci": r["d_mAP50_ci"], "min_cos": r["min_cosine"]}
    fp32 = rep.manifest["results"][0]
    return {"fp32": [fp32["mAP50"], fp32["mAP50_95"]], "backends": rows, "seconds": round(time.monotonic() - t, 1),
            "images": rep.manifest["evaluation"]["images"]}


def with_more_test(manifest: Path, more: Path, out: Path) -> Path:
    """``manifest`` with every image of ``more`` added to its test split; its val and train are unchanged."""
    from dataclasses import replace

    from dsops.core.manifest import Manifest

    base, extra = Manifest.read(manifest), Manifest.read(more)
    if extra.classes != base.classes:
        raise SystemExit(f"--more-test {more}: classes {extra.classes} differ from {manifest}'s {base.classes}")
    names = {s.name for s in base.sources}
    rename = {s.name: f"more-test-{s.name}" for s in extra.sources}
    if names & set(rename.values()):
        raise SystemExit(f"--more-test {more}: {manifest} already has a source named more-test-*")
    merged = Manifest(base.name, list(base.classes),
                      list(base.sources) + [replace(s, name=rename[s.name]) for s in extra.sources],
                      list(base.samples) + [x.replace(source=rename[x.source], split="test", group=None)
                                            for x in extra.samples],
                      {**base.meta, "more_test": {"manifest": str(more), "version": extra.version}})
    merged.write(out)
    return out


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
    ap.add_argument("--no-ort", action="store_true", help="RKNN only")
    ap.add_argument("--more-test", type=Path, metavar="M.JSONL",
                    help="a manifest whose images join every model's test split (calibration is unchanged)")
    ap.add_argument("--out", type=Path, help="JSON with every run (appended to as runs finish)")
    args = ap.parse_args()
    backends = {"ort", "rknn"} - ({"rknn"} if args.no_rknn else set()) - ({"ort"} if args.no_ort else set())
    if not backends:
        ap.error("--no-rknn and --no-ort leave nothing to measure")
    models = []
    for spec in args.model:
        label, _, rest = spec.partition("=")
        run, _, manifest = rest.rpartition(":")
        if not (label and run and manifest):
            ap.error(f"--model {spec!r}: expected LABEL=RUN:MANIFEST")
        models.append((label, Path(run), Path(manifest)))
    results = json.loads(args.out.read_text()) if args.out and args.out.is_file() else []
    # a row is keyed by (model, recipe, seed); a later run with another backend adds that backend to the row
    rows = {(r["model"], r["recipe"], r["seed"]): r for r in results}
    with tempfile.TemporaryDirectory(prefix="dsops-int8-recipes-") as tmp:
        for label, run, manifest in models:
            imgsz = imgsz_of(run)
            if args.more_test:
                manifest = with_more_test(manifest, args.more_test, Path(tmp) / f"{label}-manifest.jsonl")
            for recipe in args.recipes:
                for seed in args.seeds:
                    row = rows.get((label, recipe, seed))
                    todo = backends - set(row["backends"]) if row else backends
                    if not todo:
                        continue
                    r = run_one(run, manifest, recipe, seed, imgsz, todo, Path(tmp) / f"{label}-{recipe}-{seed}")
                    if row:
                        if (row["fp32"], row["images"]) != (r["fp32"], r["images"]):
                            raise SystemExit(f"{args.out}: {label} {recipe} seed {seed} was measured on another "
                                             f"test set (FP32 {row['fp32']} on {row['images']} images, now "
                                             f"{r['fp32']} on {r['images']}): give this run another --out or label")
                        row["backends"].update(r["backends"])
                        row["seconds"] = round(row["seconds"] + r["seconds"], 1)
                    else:
                        r.update(model=label, recipe=recipe, seed=seed)
                        results.append(r)
                        rows[(label, recipe, seed)] = r
                    be = "  ".join(f"{k} {v['d50']:+.2f} [{v['ci'][0]:+.2f}, {v['ci'][1]:+.2f}] / {v['d5095']:+.2f}"
                                   for k, v in r["backends"].items())
                    print(f"{label} {recipe} seed {seed}: FP32 {r['fp32'][0]:.2f} / {r['fp32'][1]:.2f}  {be}  "
                          f"({r['seconds']} s, {r['images']} images)", flush=True)
                    if args.out:
                        atomic_write_json(args.out, results, indent=1)
    print()
    print(summary(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
