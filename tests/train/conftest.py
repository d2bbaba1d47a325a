"""A small split manifest from the shared synthetic dataset, for training and evaluation tests."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def synth_manifest(synth_dataset, tmp_path_factory):
    """24 synthetic 320x240 images, 4 classes, split by index: 16 train, 4 val, 4 test (subset custom)."""
    from dsops.ingest import ClassMap, SourceSpec, ingest
    from dsops.synth import CLASSES

    manifest, _ = ingest([SourceSpec(path=str(synth_dataset / "annotations"), format="voc", subset="custom",
                                     images=str(synth_dataset / "images"))], name="synth24",
                         class_map=ClassMap.from_dict({"classes": list(CLASSES)}), progress=False)
    split = ["train"] * 16 + ["val"] * 4 + ["test"] * 4
    samples = [s.replace(split=split[i % 24]) for i, s in enumerate(manifest.samples)]
    path = tmp_path_factory.mktemp("manifest") / "synth24.jsonl"
    manifest.with_samples(samples).write(path)
    return path


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """Every test here runs on one torch thread (see tests/conftest.py)."""
