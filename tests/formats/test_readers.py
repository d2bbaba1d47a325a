"""Format readers on the layouts users really have: foreign data.yaml paths, list-file splits, names as a dict,
multi-image CreateML files, format detection."""
import json

import pytest

from dsops import formats
from dsops.core.errors import DataError, UsageError
from dsops.formats import safexml
from dsops.ingest import SourceSpec, ingest


def _ul_dataset(root, make_image):
    for split, stem in (("train", "t1"), ("train", "t2"), ("val", "v1")):
        make_image(root / "images" / split / f"{stem}.jpg")
        (root / "labels" / split).mkdir(parents=True, exist_ok=True)
        (root / "labels" / split / f"{stem}.txt").write_text("1 0.5 0.5 0.25 0.25\n")
    return root


def test_ultralytics_yaml_from_another_machine(tmp_path, make_image):
    root = _ul_dataset(tmp_path / "ds", make_image)
    (root / "data.yaml").write_text("path: /home/someone/datasets/drones\ntrain: images/train\nval: images/val\n"
                                    "names:\n  0: bird\n  1: drone\n")
    assert formats.detect(root) == "ultralytics"
    m, r = ingest([SourceSpec(str(root))], name="u", progress=False)
    assert r.balanced and r.errors == 0 and m.classes == ["bird", "drone"]
    assert {s.image: s.split for s in m.samples} == {"images/train/t1.jpg": "train", "images/train/t2.jpg": "train",
                                                     "images/val/v1.jpg": "val"}
    assert all(s.boxes[0].cls == 1 for s in m.samples)
    assert any(f.code == "layout-info" and "does not exist here" in f.message for _, f in r.findings)


def test_ultralytics_list_file_splits_and_name_list(tmp_path, make_image):
    root = _ul_dataset(tmp_path / "ds", make_image)
    (root / "train.txt").write_text("./images/train/t1.jpg\n./images/train/t2.jpg\n../../etc/passwd.jpg\n")
    (root / "data.yaml").write_text("train: train.txt\nval: [images/val]\nnames: [bird, drone]\nnc: 2\n")
    m, r = ingest([SourceSpec(str(root / "data.yaml"), "ultralytics")], name="u", progress=False)
    assert sorted(s.image for s in m.samples) == ["images/train/t1.jpg", "images/train/t2.jpg", "images/val/v1.jpg"]
    (esc,) = [f for _, f in r.findings if f.code == "path-escapes-root"]
    assert esc.file == "train.txt" and esc.line == 3


def test_ultralytics_names_must_fit(tmp_path, make_image):
    root = _ul_dataset(tmp_path / "ds", make_image)
    (root / "data.yaml").write_text("train: images/train\nval: images/val\nnames: {0: a, 2: b}\n")
    with pytest.raises(DataError, match="not 0..1"):
        ingest([SourceSpec(str(root))], name="u", progress=False)


def test_createml_file_with_several_images(tmp_path, make_image):
    for n in ("a", "b", "c"):
        make_image(tmp_path / f"{n}.jpg", 64, 48)
    items = [{"image": "a.jpg", "verified": False, "annotations": [
                 {"label": "drone", "coordinates": {"x": 20, "y": 20, "width": 10, "height": 8}}]},
             {"image": "b.jpg", "verified": True, "annotations": []}]
    (tmp_path / "all.json").write_text(json.dumps(items))
    assert formats.detect(tmp_path) == "createml"
    m, r = ingest([SourceSpec(str(tmp_path))], name="c", progress=False)
    s = {x.image: x for x in m.samples}
    assert s["a.jpg"].boxes[0].xyxy == (15, 16, 25, 24)
    assert s["b.jpg"].annotation == "all.json" and not s["b.jpg"].boxes and s["c.jpg"].annotation is None
    assert r.background == 2


def test_detect_refuses_what_it_cannot_tell(tmp_path):
    (tmp_path / "notes.md").write_text("hello")
    with pytest.raises(UsageError, match="cannot tell"):
        formats.detect(tmp_path)


def test_safexml_keeps_lines_and_refuses_dtds():
    root = safexml.parse(b"<annotation>\n <object>\n  <name>drone</name>\n </object>\n</annotation>")
    assert root.find("object").line == 2 and root.find("object").findtext("name") == "drone"
    with pytest.raises(safexml.XMLForbidden):
        safexml.parse(b'<!DOCTYPE a SYSTEM "http://example.com/a.dtd"><a/>')
    with pytest.raises(safexml.XMLMalformed):
        safexml.parse(b"<a><b></a>")


def test_voc_in_a_declared_non_utf8_encoding(tmp_path, make_image):
    make_image(tmp_path / "a.jpg", 64, 48)
    xml = ('<?xml version="1.0" encoding="gbk"?>\n<annotation><filename>a.jpg</filename>'
           '<object><name>无人机</name><bndbox><xmin>1</xmin><ymin>2</ymin><xmax>30</xmax><ymax>40</ymax></bndbox>'
           '</object></annotation>')
    (tmp_path / "a.xml").write_bytes(xml.encode("gbk"))
    m, r = ingest([SourceSpec(str(tmp_path), "voc")], name="g", progress=False)
    assert r.errors == 0 and m.classes == ["无人机"] and m.samples[0].boxes[0].xyxy == (1, 2, 30, 40)
