"""Generated data with planted near duplicates and frame sequences: the audit finds every planted pair in a naive
split, and dsops' split never separates them. Then DroneNet: the paper's 2363/301 with zero leakage, and the
audit of DroneNet's own train.txt / test.txt."""
import json
from collections import Counter
from dataclasses import replace

import pytest

from dsops.core import Box, Manifest, Sample, Source
from dsops.core.io import sha256_file
from dsops.core.schema import validate
from dsops.similarity import plant
from dsops.split import SplitConfig, split_manifest
from dsops.split.splitter import apply_list_splits, audit_split


@pytest.fixture(scope="module")
def planted_with_clips(tmp_path_factory):
    """40 synthetic stills, 20 planted copies of them, and 3 clips of 8 frames (clipNN_000000.jpg)."""
    import cv2

    from dsops.synth import SequenceConfig, SynthConfig, render_clip, render_image

    root = tmp_path_factory.mktemp("gen")
    cfg = SynthConfig(camera=SynthConfig().camera.with_size(320, 240), classes=("drone1", "drone2", "drone3"),
                      seed=11)
    samples = []

    def add(rgb, objects, name):
        path = root / name
        cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])
        boxes = tuple(Box(cfg.classes.index(o.cls), *o.box.xyxy) for o in objects)
        samples.append(Sample(name, sha256_file(path), 320, 240, boxes, "gen", None, "custom"))

    for i in range(40):
        rgb, objects, _ = render_image(cfg, i)
        add(rgb, objects, f"still{i:03d}.jpg")
    seq = replace(cfg, sequence=SequenceConfig(clips=3, frames=8, trajectory="lateral", d0=8, d1=20))
    for clip in range(3):
        for f, _, rgb, objects, _ in render_clip(seq, clip):
            add(rgb, objects, f"clip{clip:02d}_{f:06d}.jpg")
    m = Manifest("gen", list(cfg.classes), [Source("gen", str(root), "synth", "custom")], samples)
    stills = m.with_samples(samples[:40])
    with_copies, pairs = plant.plant(stills, tmp_path_factory.mktemp("copies"), 20, seed=3)
    full = Manifest("gen", m.classes, with_copies.sources, with_copies.samples + samples[40:])
    return full, pairs


def _naive(m: Manifest) -> Manifest:
    """Every 4th image to test, by position: what a split that ignores duplicates does."""
    return m.with_samples([s.replace(split="test" if i % 4 == 1 else "train") for i, s in enumerate(m.samples)])


def test_audit_finds_every_planted_pair_a_naive_split_separates(planted_with_clips, tmp_path):
    m, pairs = planted_with_clips
    naive = _naive(m)
    doc = audit_split(naive, SplitConfig(), cache=tmp_path / "c.json")
    split = {s.key: s.split for s in naive.samples}
    crossing = {frozenset((p.original, p.copy)) for p in pairs if split[p.original] != split[p.copy]}
    found = {frozenset((p["a"], p["b"])) for p in doc["pairs"]}
    assert crossing and crossing <= found
    # nothing else among the stills (all different photos); frames of a clip are near duplicates of each other too
    assert {f for f in found if not any(k.startswith("gen:clip") for k in f)} == crossing
    clips = {g["group"].split(":")[1].split("_")[0] for g in doc["groups"]}
    assert clips == {"clip00", "clip01", "clip02"} and not doc["clean"]


def test_split_never_separates_planted_pairs_or_clips(planted_with_clips, tmp_path):
    m, pairs = planted_with_clips
    cfg = SplitConfig(subsets={"custom": replace(SplitConfig().subsets["custom"], test=0.3)})
    out, report = split_manifest(m, cfg, cache=tmp_path / "c.json")
    split = {s.key: s.split for s in out.samples}
    assert all(split[p.original] == split[p.copy] for p in pairs)
    by_clip = {}
    for s in out.samples:
        if s.image.startswith("clip"):
            by_clip.setdefault(s.image[:6], set()).add(s.split)
    assert len(by_clip) == 3 and all(len(v) == 1 for v in by_clip.values())
    doc = report.to_dict()
    assert doc["leakage"]["clean"] and doc["groups"]["links"]["near"] >= len(pairs)
    assert doc["groups"]["links"]["sequence"] == 3 * 7
    assert report.counts("custom", "test") == round(0.3 * len(m))   # exact, with 20 pairs and 3 clips of 8
    validate(json.loads(json.dumps(doc)), "split-report")
    # same input, same bytes; the cache changes nothing
    again, _ = split_manifest(m, cfg, cache=tmp_path / "c.json")
    assert again.content_hash() == out.content_hash()



@pytest.fixture(scope="module")
def dronenet_manifest(dronenet):
    from dsops.ingest import ClassMap, SourceSpec, ingest

    spec = SourceSpec(str(dronenet / "normalized-labels"), "yolo", "generalization", images=str(dronenet / "images"),
                      classes=str(dronenet / "drone.names"))
    # header reads only: the split decodes every image for its hashes anyway
    m, _ = ingest([spec], name="dronenet", class_map=ClassMap(rename={"Drone": "drone"}), decode=False,
                  progress=False)
    return apply_list_splits(m, {"train": dronenet / "train.txt", "test": dronenet / "test.txt"})


@pytest.mark.dronenet
def test_dronenet_paper_split_is_leak_free_and_its_own_split_is_not(dronenet_manifest, tmp_path):
    m = dronenet_manifest
    assert Counter(s.split for s in m.samples) == {"train": 2389, "test": 266, None: 9}
    out, report = split_manifest(m, SplitConfig(), cache=tmp_path / "c.json")
    assert [report.counts("generalization", k) for k in ("train", "val", "test")] == [2127, 236, 301]
    doc = report.to_dict()
    assert doc["leakage"]["clean"] and doc["leakage"]["cross_split_pairs"] == 0
    # the near-duplicate clusters are small: the geometric check keeps plain-sky photos apart
    nd = doc["near_duplicates"]
    assert 150 <= nd["clusters"] <= 300 and nd["largest_cluster"] <= 12, nd
    # DroneNet's shipped train.txt / test.txt put burst shots of one shoot on both sides
    shipped = doc["source_split_audit"]
    assert shipped["cross_split_pairs"] >= 40 and shipped["split_counts"] == {"None": 9, "test": 266, "train": 2389}
    assert all({p["split_a"], p["split_b"]} == {"train", "test"} for p in shipped["pairs"])
