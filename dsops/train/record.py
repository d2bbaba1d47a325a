"""What a run folder records: the run record (run.json), the per-epoch results.csv, and the environment."""
from __future__ import annotations

import csv
import io
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from dsops.core.io import atomic_write_text, sha256_json
from dsops.core.manifest import Manifest

RESULTS_COLUMNS = ("epoch", "time", "train/box", "train/cls", "train/dfl", "lr/pg0", "lr/pg1", "lr/pg2",
                   "metrics/precision", "metrics/recall", "metrics/mAP50", "metrics/mAP50-95", "fitness", "img_s")
PACKAGES = ("torch", "numpy", "albumentations", "opencv-python-headless", "faster-coco-eval", "onnx", "onnxruntime")


def package_versions() -> dict:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def code_version() -> dict:
    """dsops version, and the git commit of the checkout it runs from (with a dirty flag) when there is one."""
    from dsops import __version__

    root = Path(__file__).resolve().parents[2]
    info = {"dsops": __version__, "git_commit": None, "git_dirty": None}
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        if commit.returncode == 0:
            info["git_commit"] = commit.stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "--", "dsops"], cwd=root, capture_output=True,
                                   text=True, timeout=10)
            info["git_dirty"] = bool(dirty.stdout.strip())
    except (OSError, subprocess.TimeoutExpired):  # no git on this machine: the package version stands alone
        pass
    return info


def split_hashes(manifest: Manifest) -> dict:
    """A hash of the sample keys in each split: two runs trained on the same split show the same hash."""
    out = {}
    for split in sorted({s.split for s in manifest.samples if s.split}):
        keys = sorted(s.key for s in manifest.samples if s.split == split)
        out[split] = {"count": len(keys), "sha256": sha256_json(keys)}
    return out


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
