"""Manifest -> every dataset writer -> ingest gives back the same images, splits, classes and boxes."""
import json

import pytest

from dsops import formats
from dsops.core import Box, Manifest, Sample, Source
from dsops.core.io import sha256_file
from dsops.formats import coco
from dsops.ingest import SourceSpec, ingest

CLASSES = ["drone1", "drone2", "drone"]
BOXES = {
    "a.jpg": (Box(0, 3.25, 4.5, 30.75, 40.125), Box(2, 50, 10, 80, 47, difficult=True)),
    "b.png": (Box(1, 0, 0, 80, 60, truncated=True),),
    "c.jpg": (),                                    # background, annotated as empty
    "d.jpg": (Box(2, 10.5, 11.5, 12.5, 13.5), Box(2, 20, 20, 40, 40)),
}
SPLITS = {"a.jpg": "train", "b.png": "val", "c.jpg": "val", "d.jpg": "test"}


@pytest.fixture
def manifest(tmp_path, make_image):
    root = tmp_path / "src"
    samples = []
    for name, boxes in BOXES.items():
        p = make_image(root / name, 80, 60)
        samples.append(Sample(name, sha256_file(p), 80, 60, boxes, "src", name.rsplit(".", 1)[0] + ".txt",
                              "custom", SPLITS[name]))
    samples.append(Sample("e.jpg", sha256_file(make_image(root / "e.jpg", 80, 60)), 80, 60, (), "src", None,
                          "custom", "train"))  # background without annotation file
    return Manifest("rt", CLASSES, [Source("src", str(root), "synth", "custom")], samples)


READ_BACK = {  # how each written layout is read again
    "ultralytics": lambda out: SourceSpec(str(out / "data.yaml"), "ultralytics"),
    "yolo": lambda out: SourceSpec(str(out / "labels"), "yolo", images=str(out / "images")),
    "voc": lambda out: SourceSpec(str(out / "Annotations"), "voc", images=str(out / "images")),
    "createml": lambda out: SourceSpec(str(out / "annotations"), "createml", images=str(out / "images")),
    "coco": lambda out: SourceSpec(str(out / "annotations.json"), "coco"),
}
# VOC stores integers (rounded, min clamped to 1 as LabelImg does); YOLO keeps 6 decimals of normalized values
TOLERANCE_PX = {"ultralytics": 80 * 5e-7, "yolo": 80 * 5e-7, "voc": 0, "createml": 1e-9, "coco": 1e-9}


@pytest.mark.parametrize("fmt", formats.WRITERS)
def test_writer_then_reader_gives_the_same_dataset(fmt, manifest, tmp_path):
    out = tmp_path / fmt
    result = formats.get(fmt).write(manifest, out)
    assert result["images"] == 5 and result["boxes"] == 5
    assert formats.detect(out / "data.yaml" if fmt == "ultralytics" else out / "annotations.json"
                          if fmt == "coco" else out / {"yolo": "labels", "voc": "Annotations",
                                                       "createml": "annotations"}[fmt]) == fmt
    back, report = ingest([READ_BACK[fmt](out)], name="rt", progress=False)
    assert report.balanced and report.errors == 0 and report.warnings == 0
    # VOC and CreateML carry no class list: names come back in order of first appearance
    assert back.classes == CLASSES if fmt not in ("voc", "createml") else set(back.classes) == set(CLASSES)
    got = {s.image.rsplit("/", 1)[-1]: s for s in back.samples}
    assert set(got) == {s.image for s in manifest.samples}
    for s in manifest.samples:
        g = got[s.image]
        assert g.sha256 == s.sha256 and (g.width, g.height) == (s.width, s.height)
        assert [back.classes[b.cls] for b in g.boxes] == [CLASSES[b.cls] for b in s.boxes]
        for a, b in zip(s.boxes, g.boxes):
            expect = formats.voc.labelimg_bndbox(a, "nearest") if fmt == "voc" else a.xyxy
            assert max(abs(x - y) for x, y in zip(expect, b.xyxy)) <= TOLERANCE_PX[fmt]
            if fmt == "voc":  # flags kept; an edge box is 'truncated' the way LabelImg marks it
                edge = formats.voc.labelimg_truncated(formats.voc.labelimg_bndbox(a, "nearest"), s.width, s.height)
                assert (a.difficult, a.truncated or edge) == (b.difficult, b.truncated)
        if fmt == "ultralytics":
            assert g.split == s.split
    # background images stay background, with or without their (empty) annotation file
    assert got["e.jpg"].boxes == () and got["c.jpg"].boxes == ()
    if fmt in ("ultralytics", "yolo", "voc", "createml"):
        assert got["e.jpg"].annotation is None and got["c.jpg"].annotation is not None


def test_ultralytics_rewrite_is_identical(manifest, tmp_path):
    formats.get("ultralytics").write(manifest, tmp_path / "one")
    back, _ = ingest([SourceSpec(str(tmp_path / "one" / "data.yaml"))], name="rt", progress=False)
    formats.get("ultralytics").write(back, tmp_path / "two")
    for p in sorted((tmp_path / "one" / "labels").rglob("*.txt")):
        assert p.read_bytes() == (tmp_path / "two" / p.relative_to(tmp_path / "one")).read_bytes()


def test_unsplit_manifest_writes_a_flat_layout_read_back_unsplit(manifest, tmp_path):
    flat = manifest.with_samples(s.replace(split=None) for s in manifest.samples)
    formats.get("ultralytics").write(flat, tmp_path / "flat")
    assert (tmp_path / "flat" / "images" / "a.jpg").is_file()
    back, _ = ingest([SourceSpec(str(tmp_path / "flat"))], name="rt", progress=False)
    assert {s.split for s in back.samples} == {None} and len(back.samples) == 5


def test_coco_dict_is_what_evaluators_read(manifest, tmp_path):
    from pycocotools.coco import COCO

    coco.write_json(tmp_path / "gt.json", manifest)
    gt = COCO(str(tmp_path / "gt.json"))
    assert sorted(gt.getCatIds()) == [1, 2, 3] and len(gt.getImgIds()) == 5
    (ann,) = gt.loadAnns(gt.getAnnIds(imgIds=[2]))
    assert ann["bbox"] == [0, 0, 80, 60] and ann["category_id"] == coco.category_id(1) and ann["area"] == 4800
    d = json.loads((tmp_path / "gt.json").read_text())
    assert [i["dsops_key"] for i in d["images"]] == [s.key for s in manifest.samples]


def test_synth_voc_and_yolo_agree(synth_dataset):
    vm, vr = ingest([SourceSpec(str(synth_dataset / "annotations"), "voc", images=str(synth_dataset / "images"))],
                    name="v", progress=False)
    ym, yr = ingest([SourceSpec(str(synth_dataset / "labels"), "yolo", images=str(synth_dataset / "images"))],
                    name="y", progress=False)
    assert vr.balanced and yr.balanced and vr.errors == yr.errors == 0
    assert len(vm.samples) == len(ym.samples) == 24
    for a, b in zip(vm.samples, ym.samples):
        assert a.image == b.image and len(a.boxes) == len(b.boxes)
        for x, y in zip(a.boxes, b.boxes):
            assert vm.classes[x.cls] == ym.classes[y.cls]
            # VOC holds LabelImg's integer corners, YOLO the renderer's exact ones: under a pixel apart
            assert max(abs(p - q) for p, q in zip(x.xyxy, y.xyxy)) < 1.0
