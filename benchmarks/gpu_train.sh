#!/usr/bin/env bash
# The GPU side of benchmarks/gpu_train.py (its docstring has the whole procedure): installs the wheels `prepare`
# carried (none is downloaded: the machine has no network), runs one side, and leaves its summary in $OUT.
#
#   bash benchmarks/gpu_train.sh dsops|ultralytics|both [more `gpu_train.py run` options, e.g. --budget-s 300]
#
# DATA: the folder `prepare` wrote (default .gpu, carried); OUT: where the summary goes (the device tool's $OUT, or
# runs/gpu). Runs and checkpoints stay in $WORK (local disk), so $OUT holds a few small files only.
set -euo pipefail
side=${1:?usage: gpu_train.sh dsops|ultralytics|both [options]}
shift
DATA=${DATA:-.gpu}
OUT=${OUT:-runs/gpu}
WORK=${WORK:-/tmp/dsops-gpu}
mkdir -p "$OUT" "$WORK"
if compgen -G "$DATA/whl/*.whl" >/dev/null; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site \
        "$DATA"/whl/*.whl
    export PYTHONPATH=/tmp/site${PYTHONPATH:+:$PYTHONPATH}
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
set -o pipefail
PYTHONUNBUFFERED=1 python3 benchmarks/gpu_train.py run --data "$DATA" --out "$WORK" --side "$side" "$@" 2>&1 \
    | tee "$OUT/$side.log"
for s in dsops ultralytics; do
    [ -f "$WORK/$s.json" ] && cp "$WORK/$s.json" "$OUT/"
done
[ -f "$WORK/dsops-run/results.csv" ] && cp "$WORK/dsops-run/results.csv" "$OUT/dsops-results.csv"
[ -f "$WORK/ultralytics-run/results.csv" ] && cp "$WORK/ultralytics-run/results.csv" "$OUT/ultralytics-results.csv"
exit 0
