"""Shared fixtures. Everything a test writes goes under pytest's tmp_path or the project's .dsops/ folder."""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DRONENET = Path(os.environ.get("DSOPS_DRONENET", ROOT.parent / "shared" / "datasets" / "drone-net"))

# Keep FiftyOne's database and config inside the project and off the network, before anything imports it.
# Forced, not defaulted: a developer's own setting must never point the tests at their real database.
_TEST_DB = str(ROOT / ".dsops" / "test-fiftyone-db")
os.environ["FIFTYONE_DATABASE_DIR"] = _TEST_DB
os.environ["DSOPS_FIFTYONE_DB_DIR"] = _TEST_DB
os.environ.setdefault("FIFTYONE_DO_NOT_TRACK", "true")
os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")


@pytest.fixture(autouse=True, scope="session")
def layout_cache(tmp_path_factory):
    """The trainer's memory-layout cache (dsops.train.layout) for this test session only, never the user's."""
    os.environ["DSOPS_CACHE_DIR"] = str(tmp_path_factory.mktemp("dsops-cache"))


def load_benchmark(name: str):
    """benchmarks/NAME.py as a module: the benchmarks are scripts, not a package, and their tests call them."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def dronenet() -> Path:
    if not (DRONENET / "images").is_dir():
        pytest.skip(f"DroneNet not found at {DRONENET} (set DSOPS_DRONENET to its folder)")
    return DRONENET


@pytest.fixture(scope="session")
def synth_dataset(tmp_path_factory) -> Path:
    """A small synthetic dataset (24 images, 320x240, all four classes, VOC + YOLO + truth.json); seed 0.

    Layout: images/*.jpg, annotations/*.xml (LabelImg VOC), labels/*.txt + labels/classes.txt (LabelImg YOLO),
    truth.json (exact boxes, distances, widths). Three of the images (6, 7, 22) have no drone."""
    from dsops.synth import SynthConfig, render_dataset

    out = tmp_path_factory.mktemp("synth") / "synth24"
    cfg = SynthConfig(num_images=24, camera=SynthConfig().camera.with_size(320, 240), max_objects=3,
                      background_fraction=0.1, seed=0)
    render_dataset(out, cfg, progress=False)
    return out


@pytest.fixture
def make_image():
    """``make_image(path, w=64, h=48, ext=None)`` writes a small real image (noise, so sha256s differ) and
    returns its path; the format follows the suffix (.jpg, .png, .bmp)."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)

    def make(path, w: int = 64, h: int = 48) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        assert cv2.imwrite(str(path), rng.integers(0, 255, (h, w, 3), dtype=np.uint8))
        return path

    return make


@pytest.fixture
def one_torch_thread():
    """One intra-op torch thread. Small models on a shared 2-core machine: OpenMP's spinning barriers make two
    contending threads ~10x slower than one. Folders of torch-heavy tests make it autouse in their conftest."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def rknn_python() -> Path | None:
    """The RKNN Toolkit 2 interpreter: $DSOPS_RKNN_PYTHON, else the `dsops rknn setup` environment."""
    from dsops.export.rknn_env import env_path, env_python

    explicit = os.environ.get("DSOPS_RKNN_PYTHON")
    if explicit:
        return Path(explicit)
    p = env_python(env_path())
    return p if p.is_file() else None


@pytest.fixture(scope="session")
def rknn_py() -> Path:
    p = rknn_python()
    if p is None:
        pytest.skip("no RKNN Toolkit 2 environment: run `dsops rknn setup` (CI builds or restores "
                    "VENV/dsops-rknn-env) or set DSOPS_RKNN_PYTHON")
    return p
