"""train-config exclude_unreviewed: pre-labelled images nobody reviewed are neither trained on nor scored against."""
from __future__ import annotations

from dataclasses import replace

from dsops.core.manifest import Manifest
from dsops.train.config import TrainConfig
from dsops.train.trainer import Trainer
from tests.train.test_trainer import TINY


def test_unreviewed_images_are_left_out(synth_manifest, tmp_path):
    m = Manifest.read(synth_manifest)
    samples = []
    for i, s in enumerate(m.samples):
        if i % 4 == 1:      # every fourth image: pre-labelled, never reviewed (tag and model boxes)
            s = s.replace(tags=[*s.tags, "prelabel:unreviewed"],
                          boxes=[replace(b, source="model", score=0.5) for b in s.boxes])
        elif i % 4 == 2:    # reviewed: accepted model boxes stay
            s = s.replace(tags=[*s.tags, "prelabel:reviewed"],
                          boxes=[replace(b, source="model", score=0.5, reviewed=True) for b in s.boxes])
        samples.append(s)
    path = tmp_path / "m.jsonl"
    m.with_samples(samples).write(path)
    n_train = sum(s.split == "train" for s in samples)
    n_val = sum(s.split == "val" for s in samples)
    bad_train = sum(s.split == "train" and "prelabel:unreviewed" in s.tags for s in samples)
    bad_val = sum(s.split == "val" and "prelabel:unreviewed" in s.tags for s in samples)
    assert bad_train and bad_val
    keep = Trainer(TrainConfig(**TINY), path, tmp_path / "all", progress=False)
    assert len(keep.train_set) == n_train and len(keep.val_samples) == n_val
    drop = Trainer(TrainConfig(**TINY, exclude_unreviewed=True), path, tmp_path / "reviewed", progress=False)
    assert len(drop.train_set) == n_train - bad_train and len(drop.val_samples) == n_val - bad_val
    assert not any("prelabel:unreviewed" in s.tags for s in drop.val_samples)
