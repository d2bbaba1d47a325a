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


# --- one trained model and one export of it, shared by tests/export and the board guide's test (tests/deploy) ----
# Defined here, once: a session fixture imported into two folders' conftests would be two fixtures, trained twice.
TRAINED_IMGSZ = 160  # boxes of 15-115 px at the network input


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory) -> tuple[Path, Path, int]:
    """(run folder, split manifest, imgsz): ADG-YOLO trained with `dsops.train` for 60 epochs (240 AdamW steps) at
    160 px on 64 synthetic frames with one class (32 train, 24 val, 8 test). Weak, but trained: its score maps are far from the prior, so
    INT8 cosines mean something (a random-weights model gives meaningless ones)."""
    from dsops.ingest import ClassMap, SourceSpec, ingest
    from dsops.synth import CLASSES, SynthConfig, render_dataset
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    root = tmp_path_factory.mktemp("export-e2e")
    data = root / "synth64"
    render_dataset(data, SynthConfig(num_images=64, camera=SynthConfig().camera.with_size(320, 240),
                                     classes=(CLASSES[0],), max_objects=2, width_px=(30.0, 230.0),
                                     background_fraction=0.05, seed=1), progress=False)
    manifest, _ = ingest([SourceSpec(path=str(data / "annotations"), format="voc", subset="custom",
                                     images=str(data / "images"))], name="synth64",
                         class_map=ClassMap.from_dict({"classes": [CLASSES[0]]}), progress=False)
    split = ["train"] * 32 + ["val"] * 24 + ["test"] * 8
    samples = sorted(manifest.samples, key=lambda s: s.key)
    path = root / "synth64.jsonl"
    manifest.with_samples([s.replace(split=split[i]) for i, s in enumerate(samples)]).write(path)
    # nbs = batch: an optimizer step every batch (the default nbs 64 would give 7 steps in this whole run)
    # one thread: with other jobs on the cores, torch's thread pool oversubscribes them (40x slower here)
    cfg = TrainConfig(model="adg-yolo", imgsz=TRAINED_IMGSZ, epochs=60, batch=8, nbs=8, optimizer="AdamW",
                      lr0=0.002, mosaic=0.0, close_mosaic=0, warmup_epochs=1.0, workers=0, device="cpu",
                      precision="fp32", plots=False, val_interval=1000, threads=1)
    train(cfg, path, root / "run")
    return root / "run", path, TRAINED_IMGSZ


@pytest.fixture(scope="session")
def exported(trained_run, rknn_py, tmp_path_factory):
    """(exit code, export folder, manifest, imgsz): `dsops export int8` of ``trained_run`` with the RKNN model."""
    from dsops.cli import main

    run, manifest, imgsz = trained_run
    out = tmp_path_factory.mktemp("export") / "exp"
    # no --imgsz: the export takes the size the run trained at; the default gate (1 point, bootstrap)
    rc = main(["export", "int8", str(run), "--manifest", str(manifest), "-o", str(out),
               "--rknn-python", str(rknn_py), "--calib-seed", "7"])
    return rc, out, manifest, imgsz
