"""The labelling loop's Must show: prelabel -> LabelImg files that LabelImg's own save reproduces byte for byte ->
a person edits some (moves, deletes, adds, verifies, leaves alone) -> re-ingest counts each kind right and loses
nothing. The detector is a fixed fake backend (dsops.inference.Backend) so every box is known; one test
runs a real (untrained) checkpoint through `dsops prelabel` and `dsops ingest` on the command line."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from dsops.core.types import Box
from dsops.inference import Backend
from dsops.formats import createml, voc, yolo
from dsops.inference import Detections
from dsops.ingest import SourceSpec, ingest
from dsops.prelabel import SIDECAR_NAME, prelabel
from dsops.formats import prelabel_sidecar as sidecar_mod

W, H = 160, 120
NAMES = ["drone1", "drone2", "drone3"]
# per image, in file-name order, what the "model" finds: (cls, x1, y1, x2, y2, score); floats on purpose
DETS = {
    "a": [(0, 10.4, 12.6, 60.2, 50.5, 0.91), (1, 80.0, 20.0, 120.7, 70.2, 0.55), (2, 0.2, 90.0, 30.0, 119.8, 0.31)],
    "b": [(1, 40.5, 40.5, 90.5, 80.5, 0.77)],
    "c": [],                                           # the model sees nothing: an empty LabelImg file
    "d": [(0, 100.0, 10.0, 150.0, 40.0, 0.66), (2, 20.0, 60.0, 50.0, 100.0, 0.42)],
    "e": [(0, 5.0, 5.0, 25.0, 25.0, 0.99)],             # e already has a human annotation: skipped
}


class FakeBackend(Backend):
    """Detections by image: the test paints each image's index into its first pixel."""
    kind = "onnx"

    def __init__(self):
        self.names = list(NAMES)
        self.imgsz = (64, 64)

    def detect(self, rgb, conf=0.25, iou=0.7, max_det=300):
        key = "abcde"[int(rgb[0, 0, 0]) // 40]
        rows = [r for r in DETS[key] if r[5] >= conf][:max_det]
        if not rows:
            return Detections.empty()
        a = np.array(rows, np.float64)
        return Detections(a[:, 1:5].astype(np.float32), a[:, 5].astype(np.float32), a[:, 0].astype(np.int64))


def _images(folder: Path) -> dict[str, Path]:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    out = {}
    for i, k in enumerate("abcde"):
        img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
        img[0, 0] = i * 40 + 5                                  # the fake model's key (RGB = BGR: grey)
        out[k] = folder / f"{k}.png"
        assert cv2.imwrite(str(out[k]), img)
    return out


def labelimg_save(fmt: str, ann: Path, image: Path, boxes, classes, *, verified: bool = False) -> None:
    """What LabelImg 1.8.6 writes when a person saves ``boxes`` for ``image`` (the reference writers)."""
    if fmt == "voc":
        data = voc.to_bytes(filename=image.name, folder=image.parent.name, path=os.path.abspath(image), width=W,
                            height=H, boxes=boxes, classes=classes, verified=verified)
    elif fmt == "yolo":
        data = yolo.to_text(boxes, W, H, labelimg_ints=True).encode()
    else:
        data = createml.to_text([createml.item(image.name, boxes, classes, verified=verified)]).encode()
    ann.write_bytes(data)


def labelimg_open(fmt: str, out: Path, images: Path):
    """The files as LabelImg loads them: ingest reads them; LabelImg's YOLO reader rounds to whole pixels."""
    m, r = ingest([SourceSpec(str(out), fmt, images=str(images))], name="open", progress=False)
    assert r.balanced
    boxes = {}
    for s in m.samples:
        bs = list(s.boxes)
        if fmt == "yolo":
            bs = [Box(b.cls, *(round(v) for v in b.xyxy)) for b in bs]
        boxes[Path(s.image).stem] = [Box(b.cls, *b.xyxy, difficult=b.difficult) for b in bs]
    return m, boxes


@pytest.mark.parametrize("fmt", ["voc", "yolo", "createml"])
def test_round_trip_prelabel_edit_reingest(tmp_path, fmt):
    imgs = _images(tmp_path / "images")
    out = tmp_path / "labels"
    out.mkdir()
    model = tmp_path / "model.onnx"
    model.write_bytes(b"a stand-in: the fake backend does the detecting")
    # e was labelled by a person before (in this format): it must be skipped, never overwritten
    classes0 = NAMES if fmt != "yolo" else ["drone1", "drone2", "drone3"]
    if fmt == "yolo":
        yolo.write_classes(out / "classes.txt", classes0)
    human_e = [Box(2, 30, 30, 70, 60)]
    labelimg_save(fmt, out / ("e" + {"voc": ".xml", "yolo": ".txt", "createml": ".json"}[fmt]), imgs["e"], human_e,
                  classes0)
    before_e = (out / ("e" + {"voc": ".xml", "yolo": ".txt", "createml": ".json"}[fmt])).read_bytes()

    s = prelabel(tmp_path / "images", model, fmt, out, conf=0.25, backend=FakeBackend())
    suffix = {"voc": ".xml", "yolo": ".txt", "createml": ".json"}[fmt]
    assert sorted(Path(p).name for p in s["written"]) == [k + suffix for k in "abcd"]
    assert [Path(k["image"]).name for k in s["skipped"]] == ["e.png"]
    assert s["skipped"][0]["reason"] == "annotation exists"
    assert (out / ("e" + suffix)).read_bytes() == before_e
    assert s["boxes"] == 6 and s["empty"] == 1
    doc = sidecar_mod.load(out / SIDECAR_NAME)                      # schema-checked
    assert set(doc["files"]) == {k + suffix for k in "abcd"}
    rec = doc["files"]["a" + suffix]
    assert [b["score"] for b in rec["boxes"]] == pytest.approx([0.91, 0.55, 0.31])
    assert rec["boxes"][0]["xyxy"] == [10, 13, 60, 50]                # nearest pixel (LabelImg stores integers)
    assert rec["boxes"][2]["xyxy"][:2] == [1, 90]                    # xmin clamped to 1, as LabelImg saves
    assert rec["image_sha256"] == __import__("hashlib").sha256(imgs["a"].read_bytes()).hexdigest()
    assert list(doc["models"].values())[0]["names"] == NAMES

    # LabelImg opens every file with the model's boxes and, saved unchanged, writes the very same bytes
    m, opened = labelimg_open(fmt, out, tmp_path / "images")
    for k in "abcde":
        f = out / (k + suffix)
        copy = tmp_path / "resaved" / f.name
        copy.parent.mkdir(exist_ok=True)
        labelimg_save(fmt, copy, imgs[k], opened[k], m.classes)
        assert copy.read_bytes() == f.read_bytes(), f.name

    # a person reviews in LabelImg: a moves one box, deletes one, draws a new one and relabels nothing;
    # b is left alone (never opened); c (empty) gets a box drawn; d is accepted as it is (Verify, or a
    # saved change of nothing in YOLO is invisible, so there d's second box is nudged by a pixel)
    a = opened["a"]
    moved = Box(a[0].cls, a[0].x1 + 4, a[0].y1, a[0].x2 + 4, a[0].y2)
    labelimg_save(fmt, out / ("a" + suffix), imgs["a"], [moved, a[2], Box(1, 130, 80, 155, 110)], m.classes)
    labelimg_save(fmt, out / ("c" + suffix), imgs["c"], [Box(0, 60, 60, 90, 90)], m.classes)
    d = opened["d"]
    if fmt == "yolo":
        labelimg_save(fmt, out / ("d" + suffix), imgs["d"], [d[0], Box(d[1].cls, d[1].x1 + 1, *d[1].xyxy[1:])],
                      m.classes)
    else:
        labelimg_save(fmt, out / ("d" + suffix), imgs["d"], d, m.classes, verified=True)

    m2, r2 = ingest([SourceSpec(str(out), fmt, images=str(tmp_path / "images"))], name="v2", progress=False)
    assert r2.balanced and r2.images_accepted == 5 and not r2.quarantined
    c = r2.review["counts"]
    by = {Path(x.image).stem: x for x in m2.samples}
    src = {k: [b.source for b in by[k].boxes] for k in by}
    assert src["a"] == ["model-edited", "model", "human"]
    assert src["b"] == ["model"] and not by["b"].boxes[0].reviewed
    assert src["c"] == ["human"]
    assert src["e"] == ["human"]
    if fmt == "yolo":
        assert src["d"] == ["model", "model-edited"]
    else:
        assert src["d"] == ["model", "model"] and all(b.reviewed for b in by["d"].boxes)
    assert by["a"].boxes[0].score == pytest.approx(0.91) and by["a"].boxes[1].reviewed
    assert by["b"].boxes[0].score == pytest.approx(0.77)
    assert "prelabel:unreviewed" in by["b"].tags and "prelabel:reviewed" in by["a"].tags
    assert "prelabel:reviewed" in by["c"].tags and not any(t.startswith("prelabel:") for t in by["e"].tags)
    edited_d = 1 if fmt == "yolo" else 0
    assert c == {"files_reviewed": 3, "files_unreviewed": 1, "files_missing": 0, "image_changed": 0,
                 "boxes_model": 1, "boxes_accepted": 1 + (1 - edited_d) + 1, "boxes_model_edited": 1 + edited_d,
                 "boxes_human": 2, "boxes_deleted": 1, "boxes_in_missing_files": 0, "boxes_human_other": 1}
    # nothing lost: every written box is now model, accepted, edited or deleted; every box in the files is kept
    written = sum(len(f["boxes"]) for f in doc["files"].values())
    assert written == c["boxes_model"] + c["boxes_accepted"] + c["boxes_model_edited"] + c["boxes_deleted"]
    assert sum(len(x.boxes) for x in m2.samples) == (c["boxes_model"] + c["boxes_accepted"] + c["boxes_model_edited"]
                                                     + c["boxes_human"] + c["boxes_human_other"])
    (gone,) = r2.review["deleted"]
    assert gone["annotation"].endswith("a" + suffix) and gone["score"] == pytest.approx(0.55)
    # the manifest and the report carry it (schemas), and the manifest round-trips
    m2.write(tmp_path / "v2.jsonl")
    from dsops.core.manifest import Manifest
    from dsops.core.schema import validate

    back = Manifest.read(tmp_path / "v2.jsonl")
    assert [b.to_dict() for s in back.samples for b in s.boxes] == [b.to_dict() for s in m2.samples for b in s.boxes]
    assert back.meta["ingest"]["review"] == c
    validate(r2.to_dict(), "validation-report")
    assert "1 unreviewed" in r2.summary() and "1 deleted" in r2.summary()
    # the data card counts the boxes by origin
    from dsops.curate.cards import render_card

    card, _ = render_card(m2)
    row = next(ln for ln in card.splitlines() if ln.startswith("| no split |"))
    assert "## Box origin (pre-labelling)" in card
    assert row == (f"| no split | {c['boxes_human'] + c['boxes_human_other']} | {c['boxes_accepted']} | "
                   f"{c['boxes_model']} | {c['boxes_model_edited']} | 0 | 3 | 1 |")


def test_a_second_run_adds_only_new_images_and_keeps_the_record(tmp_path):
    imgs = _images(tmp_path / "images")
    model = tmp_path / "m.onnx"
    model.write_bytes(b"x")
    keep = {k: imgs[k] for k in "ab"}
    for k in "cde":
        imgs[k].rename(tmp_path / f"{k}.later.png")
    s1 = prelabel(tmp_path / "images", model, "voc", tmp_path / "images", backend=FakeBackend())
    assert len(s1["written"]) == 2 and (tmp_path / "images" / "a.xml").is_file()
    for k in "cde":
        (tmp_path / f"{k}.later.png").rename(tmp_path / "images" / f"{k}.png")
    s2 = prelabel(tmp_path / "images", model, "voc", tmp_path / "images", backend=FakeBackend())
    assert sorted(Path(p).name for p in s2["written"]) == ["c.xml", "d.xml", "e.xml"]
    assert sorted(Path(k["image"]).name for k in s2["skipped"]) == ["a.png", "b.png"]
    doc = sidecar_mod.load(tmp_path / "images" / SIDECAR_NAME)
    assert len(doc["files"]) == 5 and keep


def test_yolo_classes_file_keeps_its_ids_and_class_map_renames_and_drops(tmp_path):
    from dsops.ingest.classmap import ClassMap

    imgs = _images(tmp_path / "images")
    model = tmp_path / "m.onnx"
    model.write_bytes(b"x")
    yolo.write_classes(tmp_path / "labels" / "classes.txt", ["bird", "quad"])
    cm = ClassMap(rename={"drone1": "quad"}, drop=["drone3"])
    s = prelabel(tmp_path / "images", model, "yolo", tmp_path / "labels", class_map=cm, backend=FakeBackend())
    assert (tmp_path / "labels" / "classes.txt").read_text() == "bird\nquad\ndrone2\n"
    assert s["classes"] == ["bird", "quad", "drone2"]
    lines = (tmp_path / "labels" / "a.txt").read_text().splitlines()
    assert [ln.split()[0] for ln in lines] == ["1", "2"]               # drone1 -> quad (id 1), drone3 dropped
    rec = sidecar_mod.load(tmp_path / "labels" / SIDECAR_NAME)["files"]["a.txt"]["boxes"]
    assert [(b["label"], b.get("model_label")) for b in rec] == [("quad", "drone1"), ("drone2", None)]
    m, r = ingest([SourceSpec(str(tmp_path / "labels"), "yolo", images=str(tmp_path / "images"))], name="x",
                  progress=False)
    assert r.review["counts"]["boxes_model"] == s["boxes"]


def test_changed_image_is_not_matched(tmp_path):
    imgs = _images(tmp_path / "images")
    model = tmp_path / "m.onnx"
    model.write_bytes(b"x")
    prelabel(tmp_path / "images", model, "voc", tmp_path / "images", backend=FakeBackend())
    import cv2

    img = cv2.imread(str(imgs["a"]))
    img[5, 5] = (1, 2, 3)
    cv2.imwrite(str(imgs["a"]), img)
    m, r = ingest([SourceSpec(str(tmp_path / "images"), "voc")], name="x", progress=False)
    assert r.review["counts"]["image_changed"] == 1
    a = next(s for s in m.samples if s.image == "a.png")
    assert {b.source for b in a.boxes} == {"human"}


def test_cli_with_a_real_checkpoint(tmp_path, make_image, capsys, one_torch_thread):
    from dsops.cli import main
    from dsops.models import build_model
    from dsops.models.checkpoint import save_checkpoint

    model = build_model("adg-yolo", nc=3).eval()
    ckpt = tmp_path / "run" / "best.pt"
    ckpt.parent.mkdir()
    save_checkpoint(ckpt, {"model_config": model.config.to_dict(), "model": model.state_dict(),
                           "train_model": model.state_dict(), "names": NAMES, "epoch": 0,
                           "train_config": {"imgsz": 64}})
    for i in range(3):
        make_image(tmp_path / "frames" / f"f{i}.jpg", 96, 64)
    assert main(["prelabel", str(tmp_path / "frames"), "--model", str(tmp_path / "run"), "--format", "voc",
                 "-o", str(tmp_path / "ann"), "--conf", "0", "--max-det", "2", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert len(s["written"]) == 3 and s["boxes"] <= 6 and not s["skipped"]
    assert main(["prelabel", str(tmp_path / "frames"), "--model", str(ckpt), "--format", "voc",
                 "-o", str(tmp_path / "ann")]) == 0
    assert "0 of 3 images pre-labelled" in capsys.readouterr().out
    assert main(["ingest", str(tmp_path / "ann"), "--images", str(tmp_path / "frames"), "-o",
                 str(tmp_path / "m.jsonl")]) == 0
    assert "3 unreviewed" in capsys.readouterr().out


def test_unreadable_images_are_skipped_with_their_reason(tmp_path):
    imgs = _images(tmp_path / "images")
    (tmp_path / "images" / "z.png").symlink_to(tmp_path / "gone.png")      # a dangling link
    (tmp_path / "images" / "y.jpg").write_bytes(b"not a jpeg")
    model = tmp_path / "m.onnx"
    model.write_bytes(b"x")
    s = prelabel(tmp_path / "images", model, "voc", tmp_path / "out", backend=FakeBackend())
    reasons = {Path(k["image"]).name: k["reason"] for k in s["skipped"]}
    assert reasons["z.png"].startswith("link-dangling") and reasons["y.jpg"] == "image does not decode"
    assert len(s["written"]) == len(imgs)


class FrameFillingBackend(FakeBackend):
    """An untrained model's guesses: two boxes of one class past every edge, which both clip to the whole frame."""

    def detect(self, rgb, conf=0.25, iou=0.7, max_det=300):
        a = np.array([[-30.0, -20.0, W + 25.0, H + 40.0], [-5.0, -60.0, W + 70.0, H + 2.0]], np.float32)
        return Detections(a, np.array([0.4, 0.3], np.float32), np.array([0, 0], np.int64))


def test_boxes_that_round_to_the_same_corners_are_written_once(tmp_path):
    _images(tmp_path / "images")
    model = tmp_path / "m.onnx"
    model.write_bytes(b"x")
    s = prelabel(tmp_path / "images", model, "voc", tmp_path / "out", conf=0.0, backend=FrameFillingBackend())
    assert s["boxes"] == len(s["written"])        # one whole-frame box per image, not two
    m, report = ingest([SourceSpec(path=str(tmp_path / "out"), format="voc", images=str(tmp_path / "images"))],
                       name="t", progress=False)
    assert sum(len(x.boxes) for x in m.samples) == s["boxes"]
    assert not [f for f in report.findings if "box-duplicate" in str(f)]
