"""Datasets as users keep them: symlink farms (every format), dangling links, the strict rule, empty ingests."""
import os
import shutil
from pathlib import Path

import pytest

from dsops import formats
from dsops.cli import main
from dsops.core import Box, Manifest, Sample, Source
from dsops.core.io import sha256_file
from dsops.ingest import SourceSpec, ingest

CLASSES = ["drone", "bird"]
SPLITS = {"a.jpg": "train", "b.jpg": "train", "c.png": "val", "d.jpg": "test"}


@pytest.fixture
def store(tmp_path, make_image):
    """The photos, kept once, outside any dataset folder; and a manifest describing them."""
    root = tmp_path / "store"
    samples = [Sample(name, sha256_file(make_image(root / name, 80, 60)), 80, 60,
                      (Box(i % 2, 5, 6, 40 + i, 50),), "src", None, "custom", split)
               for i, (name, split) in enumerate(SPLITS.items())]
    return Manifest("farm", CLASSES, [Source("src", str(root), "synth", "custom")], samples)


READ_BACK = {
    "ultralytics": lambda out: SourceSpec(str(out / "data.yaml"), "ultralytics"),
    "yolo": lambda out: SourceSpec(str(out / "labels"), "yolo", images=str(out / "images")),
    "voc": lambda out: SourceSpec(str(out / "Annotations"), "voc", images=str(out / "images")),
    "createml": lambda out: SourceSpec(str(out / "annotations"), "createml", images=str(out / "images")),
    "coco": lambda out: SourceSpec(str(out / "annotations.json"), "coco"),
}


def _copied(src: Path, dst: Path) -> Path:
    """The same tree with every link replaced by a copy of its target."""
    shutil.copytree(src, dst, symlinks=False)
    return dst


@pytest.mark.parametrize("fmt", formats.WRITERS)
def test_a_symlink_farm_ingests_like_the_copied_files_in_every_format(store, tmp_path, fmt):
    farm = tmp_path / "farm" / "ds"
    formats.get(fmt).write(store, farm, images="symlink")
    links = [p for p in farm.rglob("*") if p.is_symlink()]
    assert len(links) == len(SPLITS) and all(not str(os.path.realpath(p)).startswith(str(farm)) for p in links)
    m, r = ingest([READ_BACK[fmt](farm)], name="farm", progress=False)
    assert r.errors == 0 and r.images_accepted == len(SPLITS), [str(f) for _, f in r.findings]
    # recorded as the user named them: inside the farm, never the link target's path
    assert all(not s.image.startswith("..") and "store" not in s.image for s in m.samples)
    copy = _copied(farm, tmp_path / "copy" / "ds")
    m2, _ = ingest([READ_BACK[fmt](copy)], name="farm", progress=False)
    assert m2.version == m.version and [s.to_dict() for s in m2.samples] == [s.to_dict() for s in m.samples]
    # the strict rule refuses every image and says why (VOC: once for <filename>, once for the file)
    m3, r3 = ingest([READ_BACK[fmt](farm)], name="farm", progress=False, follow_links=False)
    assert not m3.samples and r3.count("path-escapes-root") >= len(SPLITS) and r3.balanced


def test_darknet_list_of_symlinks(store, tmp_path):
    ds = tmp_path / "dk"
    (ds / "images").mkdir(parents=True)
    (ds / "labels").mkdir()
    for s in store.samples:
        (ds / "images" / s.image).symlink_to(store.image_path(s))
        formats.yolo.write_file((ds / "labels" / s.image).with_suffix(".txt"), s.boxes, s.width, s.height)
    (ds / "train.txt").write_text("".join(f"images/{s.image}\n" for s in store.samples))
    (ds / "obj.names").write_text("drone\nbird\n")
    m, r = ingest([SourceSpec(str(ds / "train.txt"), "darknet", classes=str(ds / "obj.names"))], name="d",
                  progress=False)
    assert r.errors == 0 and sorted(s.image for s in m.samples) == sorted(f"images/{k}" for k in SPLITS)


def test_symlinked_label_files_are_followed_too(store, tmp_path):
    farm = tmp_path / "farm"
    formats.get("yolo").write(store, farm, images="symlink")
    elsewhere = tmp_path / "labels-store"
    shutil.move(farm / "labels", elsewhere)
    (farm / "labels").mkdir()
    for p in elsewhere.iterdir():
        (farm / "labels" / p.name).symlink_to(p)
    m, r = ingest([READ_BACK["yolo"](farm)], name="farm", progress=False)
    assert r.errors == 0 and sum(len(s.boxes) for s in m.samples) == len(SPLITS)


def test_dangling_links_are_counted_and_named(store, tmp_path):
    farm = tmp_path / "farm"
    formats.get("ultralytics").write(store, farm, images="symlink")
    (tmp_path / "store" / "b.jpg").unlink()  # the photo behind one link is gone
    m, r = ingest([SourceSpec(str(farm / "data.yaml"))], name="farm", progress=False)
    (q,) = r.quarantined
    assert q.image == "images/train/b.jpg" and q.reasons == ["link-dangling"] and r.balanced
    (f,) = [f for _, f in r.findings if f.code == "link-dangling"]
    assert "b.jpg" in f.message and "does not exist" in f.message
    assert r.images_accepted == len(SPLITS) - 1 and r.count("image-unreadable") == 0


def test_no_follow_links_on_the_cli_and_in_the_config(store, tmp_path, capsys):
    farm = tmp_path / "farm"
    formats.get("ultralytics").write(store, farm, images="symlink")
    out = tmp_path / "m.jsonl"
    assert main(["ingest", str(farm / "data.yaml"), "-o", str(out)]) == 0 and out.is_file()
    out.unlink()
    capsys.readouterr()
    assert main(["ingest", str(farm / "data.yaml"), "--no-follow-links", "-o", str(out)]) == 1
    text = capsys.readouterr().out
    assert "path-escapes-root" in text and "no image was accepted" in text and not out.exists()
    cfg = tmp_path / "ingest.yaml"
    cfg.write_text(f"name: farm\nfollow_links: false\nsources:\n  - path: {farm / 'data.yaml'}\n")
    assert main(["ingest", "--config", str(cfg), "-o", str(out)]) == 1 and not out.exists()


def test_an_ingest_that_accepts_no_image_exits_1_and_writes_no_manifest(tmp_path, capsys):
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "only.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    (tmp_path / "ds" / "classes.txt").write_text("drone\n")
    out = tmp_path / "m.jsonl"
    assert main(["ingest", str(tmp_path / "ds"), "--format", "yolo", "-o", str(out)]) == 1
    text = capsys.readouterr().out
    assert "error: no image was accepted (1 seen, 1 quarantined)" in text
    assert not out.exists() and (tmp_path / "m.report.json").is_file()  # the reasons are kept


def test_symlinked_dronenet_layout_matches_the_copy(dronenet, tmp_path):
    """The issue's case, small: an Ultralytics tree of links into DroneNet ingests like its copy."""
    names = sorted(p.name for p in (dronenet / "images").iterdir())[:60]

    def build(root: Path, link: bool):
        for i, name in enumerate(names):
            split = "train" if i < 48 else "val"
            for kind, src in (("images", dronenet / "images" / name),
                              ("labels", dronenet / "normalized-labels" / (Path(name).stem + ".txt"))):
                dst = root / kind / split / src.name
                dst.parent.mkdir(parents=True, exist_ok=True)
                dst.symlink_to(src) if link else shutil.copy(src, dst)
        (root / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames: {0: Drone}\n")

    build(tmp_path / "links" / "dn", True)
    build(tmp_path / "copies" / "dn", False)
    ml, rl = ingest([SourceSpec(str(tmp_path / "links" / "dn" / "data.yaml"), subset="generalization")],
                    name="dn", progress=False)
    mc, _ = ingest([SourceSpec(str(tmp_path / "copies" / "dn" / "data.yaml"), subset="generalization")],
                   name="dn", progress=False)
    assert rl.images_accepted == len(names) and ml.version == mc.version
