#!/usr/bin/env bash
# GPU check (UNTESTED here: no GPU was lent to this task). Trains adg-yolo on the DroneNet generalization split at
# imgsz 640, batch 16, for as many epochs as fit in ~8 minutes, then evaluates best.pt on the test split and
# prints mAP50 / mAP50-95 next to the paper's Table 6 (95.1 / 66.5 after 500 epochs) and the training img/s.
#
#   bash benchmarks/gpu_train.sh [DRONENET_DIR] [OUT_DIR]
#
# Needs a CUDA build of torch in .venv (never installed by this script). AMP: fp16 or bf16 autocast (auto).
set -euo pipefail
D=${1:-../shared/datasets/drone-net}
OUT=${2:-runs/gpu}
PY=${PY:-.venv/bin/python}
BUDGET_S=${BUDGET_S:-480}
mkdir -p "$OUT"
$PY -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name(0))"
$PY -m dsops ingest "$D/normalized-labels" --images "$D/images" --classes "$D/drone.names" \
    --subset generalization --name dronenet -o "$OUT/dronenet.jsonl"
$PY -m dsops split "$OUT/dronenet.jsonl" -o "$OUT/split.jsonl"            # paper: 2363 train / 301 test
# Time one epoch first, then size the run to the budget (the schedule's lr decay then spans the whole run).
rm -rf "$OUT/probe"
start=$(date +%s)
$PY -m dsops train "$OUT/split.jsonl" --out "$OUT/probe" --model adg-yolo --imgsz 640 --batch 16 --epochs 1 \
    --workers 8 --device cuda --no-progress
per_epoch=$(( $(date +%s) - start ))
epochs=$(( BUDGET_S / (per_epoch > 0 ? per_epoch : 1) ))
epochs=$(( epochs < 2 ? 2 : epochs ))
echo "one epoch took ${per_epoch}s -> training ${epochs} epochs"
cat > "$OUT/train.yaml" <<YAML
model: adg-yolo
imgsz: 640
batch: 16
epochs: $epochs
close_mosaic: $(( epochs / 10 ))
warmup_epochs: $(( epochs < 10 ? 1 : 3 ))
val_split: test
val_interval: $(( epochs / 4 > 0 ? epochs / 4 : 1 ))
workers: 8
device: cuda
YAML
rm -rf "$OUT/adg640"
$PY -m dsops train "$OUT/split.jsonl" --out "$OUT/adg640" --config "$OUT/train.yaml" --no-progress
$PY -m dsops eval "$OUT/adg640" --split test --device cuda --json > "$OUT/eval.json"
$PY - "$OUT" <<'PY'
import csv, json, sys
out = sys.argv[1]
r = json.load(open(f"{out}/eval.json"))
rows = list(csv.DictReader(open(f"{out}/adg640/results.csv")))
img_s = sum(float(x["img_s"]) for x in rows) / len(rows)
print(f"adg-yolo 640, {len(rows)} epochs: mAP50 {100 * r['mAP50']:.1f}  mAP50-95 {100 * r['mAP50_95']:.1f}"
      f"   (paper Table 6, 500 epochs: 95.1 / 66.5);  train {img_s:.0f} img/s")
PY
