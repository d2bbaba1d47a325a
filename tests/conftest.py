"""Shared fixtures. Everything a test writes goes under pytest's tmp_path or the project's .dsops/ folder."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DRONENET = Path(os.environ.get("DSOPS_DRONENET", ROOT.parent / "shared" / "datasets" / "drone-net"))

# Keep FiftyOne's database and config inside the project and off the network, before anything imports it.
os.environ.setdefault("FIFTYONE_DATABASE_DIR", str(ROOT / ".dsops" / "test-fiftyone-db"))
os.environ.setdefault("FIFTYONE_DO_NOT_TRACK", "true")
os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")


@pytest.fixture(scope="session")
def dronenet() -> Path:
    if not (DRONENET / "images").is_dir():
        pytest.skip(f"DroneNet not found at {DRONENET} (set DSOPS_DRONENET to its folder)")
    return DRONENET
