"""The per-epoch results.csv of a run folder (the run record's provenance: dsops.core.provenance)."""
from __future__ import annotations

import csv
import io
from pathlib import Path

from dsops.core.io import atomic_write_text

RESULTS_COLUMNS = ("epoch", "time", "train/box", "train/cls", "train/dfl", "lr/pg0", "lr/pg1", "lr/pg2",
                   "metrics/precision", "metrics/recall", "metrics/mAP50", "metrics/mAP50-95", "fitness", "img_s")


def write_results(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=RESULTS_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k)) for k in RESULTS_COLUMNS})
    atomic_write_text(path, buf.getvalue())


def read_results(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, encoding="utf-8", newline="") as f:
        return [{k: (float(v) if v not in ("", None) else None) for k, v in r.items()} for r in csv.DictReader(f)]


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v
