"""Splits kept as folders: LabelImg train/ val/ test/ siblings, images/<split> + labels/<split>, --split, split:."""
import json
from collections import Counter
import shutil
from pathlib import Path

import pytest

from dsops.cli import main
from dsops.core import Manifest
from dsops.core.errors import UsageError
from dsops.ingest import SourceSpec, ingest
from dsops.ingest import config as ingest_config


@pytest.fixture
def labelimg_splits(tmp_path, make_image, voc_xml):
    """labelimg/{train,val}/ with images and VOC XML side by side; val holds a byte copy of a train image."""
    root = tmp_path / "labelimg"
    for split, stems in (("train", ["t1", "t2", "t3"]), ("val", ["v1"])):
        for stem in stems:
            make_image(root / split / f"{stem}.jpg")
            (root / split / f"{stem}.xml").write_text(voc_xml(f"{stem}.jpg"))
    shutil.copy(root / "train" / "t2.jpg", root / "val" / "leak.jpg")
    (root / "val" / "leak.xml").write_text(voc_xml("leak.jpg"))
    return root


def test_labelimg_split_folders_keep_their_split(labelimg_splits):
    m, r = ingest([SourceSpec(str(labelimg_splits), subset="custom")], name="", progress=False)
    assert r.errors == 0 and m.name == "labelimg"
    assert [s.name for s in m.sources] == ["labelimg-train", "labelimg-val"]
    assert {s.key: s.split for s in m.samples} == {
        "labelimg-train:t1.jpg": "train", "labelimg-train:t2.jpg": "train", "labelimg-train:t3.jpg": "train",
        "labelimg-val:leak.jpg": "val", "labelimg-val:v1.jpg": "val"}


def test_the_folder_split_is_audited_and_kept_from_the_cli(labelimg_splits, tmp_path, capsys):
    out = tmp_path / "m.jsonl"
    assert main(["ingest", str(labelimg_splits), "--subset", "custom", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["split", str(out), "--audit", "--no-near", "--cache", ""]) == 1  # leakage: exit 1
    text = capsys.readouterr().out
    assert "1 cross-split duplicate pairs" in text
    assert "train:labelimg-train:t2.jpg  val:labelimg-val:leak.jpg" in text
    kept = tmp_path / "kept.jsonl"
    assert main(["split", str(out), "--keep", "-o", str(kept), "--no-near", "--cache", ""]) == 0
    text = capsys.readouterr().out
    assert "kept" in text and "warning: the kept split leaks: 1 cross-split duplicate pairs" in text
    assert {s.key: s.split for s in Manifest.read(kept)} == {s.key: s.split for s in Manifest.read(out)}
    report = json.loads((tmp_path / "kept.report.json").read_text())
    assert report["mode"] == "kept" and report["leakage"]["cross_split_pairs"] == 1


def test_classes_txt_per_split_folder_or_shared_in_the_parent(tmp_path, make_image):
    root = tmp_path / "yolo"
    for split in ("train", "valid", "test"):
        make_image(root / split / f"{split}.jpg")
        (root / split / f"{split}.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (root / "train" / "classes.txt").write_text("bird\ndrone\n")   # LabelImg rewrote this one...
    (root / "classes.txt").write_text("drone\n")                   # ...the others use the shared file
    m, r = ingest([SourceSpec(str(root))], name="y", progress=False)
    assert r.errors == 0 and m.classes == ["bird", "drone"]
    got = {s.split: m.classes[s.boxes[0].cls] for s in m.samples}
    assert got == {"train": "bird", "val": "drone", "test": "drone"}


def test_images_and_labels_trees_without_a_data_yaml(tmp_path, make_image):
    root = tmp_path / "ul"
    for split in ("train", "val"):
        make_image(root / "images" / split / f"{split}.jpg")
        (root / "labels" / split).mkdir(parents=True)
        (root / "labels" / split / f"{split}.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (root / "classes.txt").write_text("drone\n")
    m, r = ingest([SourceSpec(str(root))], name="u", progress=False)
    assert r.errors == 0 and sorted((s.split, s.image) for s in m.samples) == [
        ("train", "images/train/train.jpg"), ("val", "images/val/val.jpg")]


def test_split_on_the_cli_and_in_the_config(tmp_path, make_image, voc_xml):
    ds = tmp_path / "extra"
    make_image(ds / "a.jpg")
    (ds / "a.xml").write_text(voc_xml("a.jpg"))
    out = tmp_path / "m.jsonl"
    assert main(["ingest", str(ds), "--split", "val", "-o", str(out)]) == 0
    assert [s.split for s in Manifest.read(out)] == ["val"]
    cfg = tmp_path / "ingest.yaml"
    cfg.write_text("name: x\nsources:\n  - path: extra\n    split: test\n")
    m, _ = ingest(ingest_config.load(cfg).sources, name="x", progress=False)
    assert [s.split for s in m.samples] == ["test"]
    cfg.write_text("name: x\nsources:\n  - path: extra\n    split: testing\n")
    assert main(["ingest", "--config", str(cfg), "-o", str(out)]) == 2  # schema: not one of train/val/test


def test_split_given_for_a_folder_of_split_folders_is_a_usage_error(labelimg_splits):
    with pytest.raises(UsageError, match="holds split folders"):
        ingest([SourceSpec(str(labelimg_splits), split="train")], name="x", progress=False)


def test_given_split_overrides_a_layouts_own_and_says_so(tmp_path, make_image):
    root = tmp_path / "ds"
    for split in ("train", "val"):
        make_image(root / "images" / split / f"{split}.jpg")
    (root / "data.yaml").write_text("train: images/train\nval: images/val\nnames: [drone]\n")
    m, r = ingest([SourceSpec(str(root / "data.yaml"), split="test")], name="x", progress=False)
    assert {s.split for s in m.samples} == {"test"}
    assert any(f.code == "layout-info" and "put in test" in f.message for _, f in r.findings)


def test_keep_needs_a_split_on_every_image(tmp_path, make_image, voc_xml, capsys):
    ds = tmp_path / "flat"
    make_image(ds / "a.jpg")
    (ds / "a.xml").write_text(voc_xml("a.jpg"))
    out = tmp_path / "m.jsonl"
    assert main(["ingest", str(ds), "--subset", "custom", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["split", str(out), "--keep", "-o", str(tmp_path / "k.jsonl"), "--no-near", "--cache", ""]) == 1
    err = capsys.readouterr().err
    assert "1 of 1 images have no split to keep" in err and "--split" in err
    assert not (tmp_path / "k.jsonl").exists()


def test_a_kept_train_test_layout_gets_a_val_from_its_train_groups(tmp_path, make_image, voc_xml, capsys):
    """LabelImg train/ + test/ folders and `dsops split --keep`: test stays as it is, val comes out of train."""
    root = tmp_path / "drones"
    for split, n in (("train", 30), ("test", 5)):
        for i in range(n):
            make_image(root / split / f"{split}{i}.jpg")
            (root / split / f"{split}{i}.xml").write_text(voc_xml(f"{split}{i}.jpg"))
    out, kept = tmp_path / "m.jsonl", tmp_path / "k.jsonl"
    assert main(["ingest", str(root), "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["split", str(out), "--keep", "-o", str(kept), "--no-near", "--cache", ""]) == 0
    text = capsys.readouterr().out
    before = {s.key: s.split for s in Manifest.read(out)}
    after = {s.key: s.split for s in Manifest.read(kept)}
    assert Counter(after.values()) == {"train": 27, "val": 3, "test": 5}  # 10 % of what test leaves
    assert all(after[k] == "test" for k, v in before.items() if v == "test")
    assert all(before[k] == "train" for k, v in after.items() if v == "val")
    assert "the kept split had no val: 3 images of its train groups are val now" in text
