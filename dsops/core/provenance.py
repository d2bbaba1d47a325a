"""Provenance: which code, which packages and which split a run, an export or a report came from."""
from __future__ import annotations

import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from dsops.core.io import sha256_json
from dsops.core.manifest import Manifest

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

    root = Path(__file__).resolve().parents[2]  # the checkout holding dsops/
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
