"""`dsops view` of a re-ingested pre-labelled folder: boxes carry source and score, and the saved view lists the
unreviewed images least certain first (on the real embedded MongoDB)."""
from __future__ import annotations

import json
import uuid

import pytest

from dsops.cli import main
from dsops.curate import fiftyone_db
from dsops.curate.fiftyone_view import PRELABEL_FIELD, REVIEW_VIEW, build_dataset, save_review_view
from dsops.ingest import SourceSpec, ingest
from dsops.prelabel import prelabel
from tests.prelabel.test_prelabel import FakeBackend, _images, labelimg_save


@pytest.fixture
def dataset_name():
    import fiftyone as fo

    fiftyone_db.connect()
    name = f"dsops-test-{uuid.uuid4().hex[:8]}"
    yield name
    if fo.dataset_exists(name):
        fo.delete_dataset(name)


def test_review_view_least_certain_first_with_scores(tmp_path, dataset_name, capsys):
    import fiftyone as fo

    imgs = _images(tmp_path / "frames")
    (tmp_path / "m.onnx").write_bytes(b"x")
    prelabel(tmp_path / "frames", tmp_path / "m.onnx", "voc", tmp_path / "frames", backend=FakeBackend())
    m0, _ = ingest([SourceSpec(str(tmp_path / "frames"), "voc")], name="loop", progress=False)
    b = next(s for s in m0.samples if s.image == "b.png")
    labelimg_save("voc", tmp_path / "frames" / "b.xml", imgs["b"], b.boxes, m0.classes, verified=True)  # reviewed
    m, _ = ingest([SourceSpec(str(tmp_path / "frames"), "voc")], name="loop", progress=False)
    build_dataset(m, name=dataset_name)
    assert save_review_view(dataset_name) == 4                        # a, c, d, e unreviewed; b verified
    ds = fo.load_dataset(dataset_name)
    view = ds.load_saved_view(REVIEW_VIEW)
    order = [s.filepath.rsplit("/", 1)[-1] for s in view]
    # c: no box (certainty 0) first, then by each image's lowest score: a 0.31, d 0.42, e 0.99
    assert order == ["c.png", "a.png", "d.png", "e.png"]
    assert view.values(PRELABEL_FIELD) == pytest.approx([0.0, 0.31, 0.42, 0.99])
    a = ds.match({"key": "frames:a.png"}).first()
    dets = a.ground_truth.detections
    assert [d.confidence for d in dets] == pytest.approx([0.91, 0.55, 0.31])
    assert {d.source for d in dets} == {"model"} and not any(d.reviewed for d in dets)
    assert main(["view", str(_write(m, tmp_path)), "--dataset", dataset_name, "--no-app", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["review"] == {"view": REVIEW_VIEW, "unreviewed_images": 4}


def _write(m, tmp_path):
    path = tmp_path / "loop.jsonl"
    m.write(path)
    return path


def test_tagging_reviewed_in_the_app_accepts_the_model_boxes(tmp_path, dataset_name, capsys):
    """A person checks an image in the App and tags it prelabel:reviewed; `dsops tags pull` accepts its boxes."""
    import fiftyone as fo

    from dsops.core.manifest import Manifest
    from dsops.ingest.origins import unreviewed

    _images(tmp_path / "frames")
    (tmp_path / "m.onnx").write_bytes(b"x")
    prelabel(tmp_path / "frames", tmp_path / "m.onnx", "voc", tmp_path / "frames", backend=FakeBackend())
    m, _ = ingest([SourceSpec(str(tmp_path / "frames"), "voc")], name="loop", progress=False)
    path = _write(m, tmp_path)
    build_dataset(m, name=dataset_name)
    ds = fo.load_dataset(dataset_name)
    fs = ds.match({"key": "frames:a.png"}).first()
    fs.tags = [*fs.tags, "prelabel:reviewed"]                         # what the App's tagger does
    fs.save()
    out = tmp_path / "accepted.jsonl"
    assert main(["tags", "pull", str(path), "--dataset", dataset_name, "-o", str(out)]) == 0
    assert "1 pre-labelled images accepted" in capsys.readouterr().out
    new = {s.image: s for s in Manifest.read(out).samples}
    assert not unreviewed(new["a.png"]) and all(b.reviewed and b.source == "model" for b in new["a.png"].boxes)
    assert new["a.png"].tags == ("prelabel:reviewed",)
    assert unreviewed(new["b.png"])
