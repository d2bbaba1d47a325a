"""Manifest -> FiftyOne dataset -> tags -> new manifest, and predictions with TP/FP/FN, on the real embedded MongoDB."""
from __future__ import annotations

import hashlib
import json
import uuid
from pathlib import Path

import cv2
import numpy as np
import pytest

from dsops.cli import main
from dsops.core import Box, Manifest, Sample, Source
from dsops.core.errors import DataError, UsageError
from dsops.core.findings import Finding, Severity
from dsops.curate import fiftyone_db
from dsops.curate.fiftyone_view import add_predictions, build_dataset, merge_tags, to_detection
from dsops.curate.predictions import read_predictions, write_predictions
from dsops.curate.tags import apply_tags, read_tags
from dsops.inference import Detections
from dsops.ingest.report import Report


def make_manifest(root: Path, n: int = 6, name: str = "fo-test") -> Manifest:
    """n cv2-written 64x48 images, one box each, with a real annotation file per image."""
    root.mkdir(parents=True, exist_ok=True)
    samples = []
    for i in range(n):
        img = np.full((48, 64, 3), 30 * i % 255, np.uint8)
        cv2.rectangle(img, (8 + i, 4), (40 + i, 36), (0, 0, 255), -1)
        cv2.imwrite(str(root / f"img{i}.png"), img)
        (root / f"img{i}.txt").write_text(f"0 {(24 + i) / 64} {20 / 48} {32 / 64} {32 / 48}\n")
        sha = hashlib.sha256((root / f"img{i}.png").read_bytes()).hexdigest()
        samples.append(Sample(f"img{i}.png", sha, 64, 48, (Box(0, 8 + i, 4, 40 + i, 36),), "cam", f"img{i}.txt",
                              subset="custom", split=("train", "val", "test")[i % 3], group=f"g{i // 2}"))
    return Manifest(name, ["drone"], [Source("cam", str(root), "yolo", "custom")], samples)


@pytest.fixture(scope="module")
def db():
    return fiftyone_db.connect()


@pytest.fixture
def dataset_name(db):
    """A unique dataset name; the dataset is deleted afterwards."""
    import fiftyone as fo

    name = f"dsops-test-{uuid.uuid4().hex[:8]}"
    yield name
    if fo.dataset_exists(name):
        fo.delete_dataset(name)
    assert not fo.dataset_exists(name)


def test_relative_xywh_from_pixel_xyxy():
    d = to_detection(Box(0, 16, 12, 48, 36), ["drone"], 64, 48)
    assert d.label == "drone" and d.bounding_box == pytest.approx([0.25, 0.25, 0.5, 0.5])


def test_merge_keeps_app_edits_and_follows_the_manifest():
    # synced {a, issue:x}; App added "exclude", removed "a"; dsops now wants {a, b} (issue:x fixed)
    assert merge_tags({"issue:x", "exclude"}, {"a", "issue:x"}, {"a", "b"}) == ["b", "exclude"]


def test_build_counts_fields_and_issue_tags(tmp_path, dataset_name):
    import fiftyone as fo

    m = make_manifest(tmp_path / "src")
    findings = [{"code": "box-outside-image", "image": "img1.png", "severity": "warning", "file": "img1.txt"},
                {"code": "box-clipped", "image": "img1.png", "severity": "warning", "file": "img1.txt"}]
    r = build_dataset(m, name=dataset_name, findings=findings)
    assert (r.num_samples, r.added, r.updated, r.removed, r.missing_images) == (6, 6, 0, 0, 0)
    ds = fo.load_dataset(dataset_name)
    assert len(ds) == 6 and ds.persistent and ds.default_classes == ["drone"]
    s = ds.match({"key": "cam:img1.png"}).first()
    assert sorted(s.tags) == ["issue:box-clipped", "issue:box-outside-image"]
    assert (s.split, s.subset, s.group, s.sha256) == ("val", "custom", "g0", m.samples[1].sha256)
    assert s.manifest_version == m.version and Path(s.filepath) == (tmp_path / "src" / "img1.png").resolve()
    assert s.metadata.width == 64 and s.metadata.height == 48
    assert s.ground_truth.detections[0].bounding_box == pytest.approx([9 / 64, 4 / 48, 32 / 64, 32 / 48])
    assert ds.count_sample_tags() == {"issue:box-clipped": 1, "issue:box-outside-image": 1}
    print(f"built {r.num_samples} samples in {r.seconds:.2f} s; database start {r.db['start_seconds']:.2f} s")


def test_refresh_updates_in_place_and_keeps_app_tags(tmp_path, dataset_name):
    import fiftyone as fo

    m = make_manifest(tmp_path / "src")
    build_dataset(m, name=dataset_name)
    ds = fo.load_dataset(dataset_name)
    ids = dict(zip(*ds.values(["key", "id"])))
    ds.select_by("key", ["cam:img2.png"]).tag_samples("relabel")   # what the App writes when a user tags
    moved = m.samples[3].replace(boxes=[Box(0, 1, 1, 20, 20)])
    m2 = m.with_samples([s for s in m.samples if s.image != "img0.png" and s.image != "img3.png"] + [moved]
                        + [make_manifest(tmp_path / "more", 7).samples[6].replace(source="cam")])
    (tmp_path / "src" / "img6.png").write_bytes((tmp_path / "more" / "img6.png").read_bytes())
    again = build_dataset(m2, name=dataset_name)
    assert (again.num_samples, again.added, again.updated, again.removed, again.unchanged) == (6, 1, 1, 1, 4)
    ds.reload()
    assert len(ds) == 6 and len(set(ds.values("key"))) == 6
    assert dict(zip(*ds.values(["key", "id"])))["cam:img2.png"] == ids["cam:img2.png"]  # same sample, not a copy
    assert ds.match({"key": "cam:img2.png"}).first().tags == ["relabel"]
    assert ds.match({"key": "cam:img3.png"}).first().ground_truth.detections[0].bounding_box == pytest.approx(
        [1 / 64, 1 / 48, 19 / 64, 19 / 48])
    assert set(ds.values("manifest_version")) == {m2.version}
    assert build_dataset(m2, name=dataset_name).unchanged == 6


def test_tag_round_trip_through_the_database_and_cli(tmp_path, dataset_name, capsys):
    import fiftyone as fo

    m = make_manifest(tmp_path / "src")
    manifest = tmp_path / "m.jsonl"
    m.write(manifest)
    annotations = {p.name: p.read_bytes() for p in (tmp_path / "src").glob("*.txt")}
    report = tmp_path / "report.json"
    Report("fo-test", findings=[("cam", Finding("box-clipped", Severity.WARNING, "img4.txt", "clipped",
                                                image="img4.png"))]).write(report)
    assert main(["view", str(manifest), "--dataset", dataset_name, "--report", str(report), "--no-app"]) == 0
    ds = fo.load_dataset(dataset_name)
    ds.select_by("key", ["cam:img0.png", "cam:img4.png"]).tag_samples("exclude")
    ds.select_by("key", ["cam:img1.png"]).tag_samples("relabel")
    assert ds.count_sample_tags() == {"exclude": 2, "relabel": 1, "issue:box-clipped": 1}

    out, snap = tmp_path / "curated.jsonl", tmp_path / "tags.json"
    capsys.readouterr()
    assert main(["tags", "pull", str(manifest), "--dataset", dataset_name, "-o", str(out), "--drop-excluded",
                 "--snapshot", str(snap), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["dropped_excluded"] == 2 and doc["samples"] == 4 and doc["tag_counts"] == {"relabel": 1}
    new = Manifest.read(out)
    assert [s.image for s in new.samples] == ["img1.png", "img2.png", "img3.png", "img5.png"]
    assert new.samples[0].tags == ("relabel",) and all(not s.tags for s in new.samples[1:])
    assert new.meta["parent_version"] == m.content_hash() and new.meta["stage"] == "tags-pull"
    assert new.samples[0].replace(tags=()) == m.samples[1]  # only the tags changed
    assert {p.name: p.read_bytes() for p in (tmp_path / "src").glob("*.txt")} == annotations

    kept = tmp_path / "kept.jsonl"
    assert main(["tags", "pull", str(manifest), "--dataset", dataset_name, "-o", str(kept)]) == 0
    assert [s.tags for s in Manifest.read(kept).samples][:2] == [("exclude",), ("relabel",)]
    assert json.loads(snap.read_text())["tags"]["cam:img4.png"] == ["exclude"]  # issue:* not copied


def test_pull_refuses_a_dataset_of_other_samples(tmp_path, dataset_name):
    m = make_manifest(tmp_path / "src")
    build_dataset(m, name=dataset_name)
    fewer = m.with_samples(m.samples[:-1])
    with pytest.raises(DataError, match="hold different samples"):
        apply_tags(fewer, read_tags(dataset_name))
    other = Manifest("another", m.classes, m.sources, m.samples)
    with pytest.raises(UsageError, match="was built from manifest"):
        apply_tags(other, read_tags(dataset_name))
    with pytest.raises(UsageError, match="belongs to manifest"):
        build_dataset(other, name=dataset_name)


def test_predictions_join_with_tp_fp_fn(tmp_path, dataset_name, capsys):
    import fiftyone as fo

    m = make_manifest(tmp_path / "src", n=3)
    manifest = tmp_path / "m.jsonl"
    m.write(manifest)
    run = tmp_path / "runs" / "adg-s"
    gt0 = m.samples[0].boxes[0]
    write_predictions(run / "predictions.jsonl", {
        "cam:img0.png": Detections(np.array([gt0.xyxy, (50, 30, 63, 47)], np.float32),   # one TP, one FP
                                   np.array([0.9, 0.4], np.float32), np.array([0, 0])),
        "cam:img1.png": Detections.empty(),                                             # its box is a FN
    }, classes=m.classes, manifest_version=m.version, model="test", split="val")
    assert len(read_predictions(run).by_key) == 2
    capsys.readouterr()
    assert main(["view", str(manifest), "--dataset", dataset_name, "--predictions", str(run), "--no-app",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    p = doc["predictions"][0]
    assert (p["pred_field"], p["eval_key"], p["num_samples"], p["tp"], p["fp"], p["fn"]) == (
        "pred_adg_s", "eval_adg_s", 2, 1, 1, 1)
    assert p["same_manifest"] and 0 < p["map50_95"] <= 1
    ds = fo.load_dataset(dataset_name)
    s0 = ds.match({"key": "cam:img0.png"}).first()
    assert (s0.eval_adg_s_tp, s0.eval_adg_s_fp, s0.eval_adg_s_fn) == (1, 1, 0)
    assert sorted(d.eval_adg_s for d in s0.pred_adg_s.detections) == ["fp", "tp"]
    assert s0.pred_adg_s.detections[0].confidence == pytest.approx(0.9)
    assert ds.match({"key": "cam:img2.png"}).first().pred_adg_s is None  # not predicted, not evaluated
    assert "eval_adg_s" in ds.list_evaluations()
    # re-adding the run replaces it instead of failing on the existing eval key
    again = add_predictions(dataset_name, read_predictions(run), run_name="adg-s")
    assert (again.tp, again.fp, again.fn) == (1, 1, 1)


def test_predictions_file_errors_name_file_and_line(tmp_path):
    path = tmp_path / "predictions.jsonl"
    path.write_text(json.dumps({"kind": "dsops.predictions", "schema_version": 1, "manifest_version": "a" * 12,
                                "classes": ["drone"]}) + "\n" + json.dumps({"key": "cam:x.png", "boxes": [
                                    {"cls": 0, "xyxy": [0, 0, 1, 1]}]}) + "\n")
    with pytest.raises(DataError, match=r"predictions.jsonl:2: .*'conf' is a required property"):
        read_predictions(tmp_path)


def test_tags_stage_applies_a_snapshot_and_the_lock_records_it(tmp_path, dataset_name, capsys):
    m = make_manifest(tmp_path / "src", n=4)
    m.write(tmp_path / "m.jsonl")
    build_dataset(m, name=dataset_name)
    import fiftyone as fo

    fo.load_dataset(dataset_name).select_by("key", ["cam:img3.png"]).tag_samples("exclude")
    read_tags(dataset_name).write(tmp_path / "tags.json")
    (tmp_path / "curate.yaml").write_text(
        "name: curate\nworkdir: work\nstages:\n  curate:\n    kind: tags\n"
        "    inputs: {manifest: m.jsonl, tags: tags.json}\n    params: {drop_excluded: true}\n"
        "    outputs: {manifest: curated.jsonl}\n")
    capsys.readouterr()
    assert main(["run", str(tmp_path / "curate.yaml"), "--json"]) == 0
    stage = json.loads(capsys.readouterr().out)["stages"][0]
    assert stage["status"] == "ran" and stage["summary"]["dropped_excluded"] == 1
    curated = Manifest.read(tmp_path / "work" / "curated.jsonl")
    assert len(curated) == 3 and curated.meta["parent_version"] == m.content_hash()
    lock = (tmp_path / "work" / "curate.lock").read_text()
    assert curated.version in lock or curated.content_hash() in lock
    assert main(["run", str(tmp_path / "curate.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stages"][0]["status"] == "skipped"


def test_predictions_written_by_dsops_eval_are_read(tmp_path):
    """The contract with `dsops eval`: its RUN/predictions.jsonl is what `dsops view --predictions` reads."""
    from dsops.evaluate.run import write_predictions as eval_write_predictions

    m = make_manifest(tmp_path / "src", n=2)
    preds = {m.samples[0].key: Detections(np.array([[1.25, 2, 30, 40]], np.float32), np.array([0.5], np.float32),
                                          np.array([0])),
             m.samples[1].key: Detections.empty()}
    eval_write_predictions(tmp_path / "predictions.jsonl", preds, m.samples, m, {"path": "runs/x/best.pt"}, "val",
                           0.001, 0.7)
    back = read_predictions(tmp_path)
    assert back.classes == m.classes and back.header["manifest_version"] == m.version
    assert back.by_key[m.samples[0].key].xyxy.tolist() == [[1.25, 2, 30, 40]] and len(back.by_key[m.samples[1].key]) == 0


def test_view_refuses_a_busy_port_and_pull_names_known_datasets(tmp_path, dataset_name, capsys):
    import socket

    m = make_manifest(tmp_path / "src", n=1)
    m.write(tmp_path / "m.jsonl")
    build_dataset(m, name=dataset_name)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["view", str(tmp_path / "m.jsonl"), "--dataset", dataset_name, "--port", str(port)]) == 2
    assert f"cannot serve the App on 127.0.0.1:{port}" in capsys.readouterr().err
    assert main(["tags", "pull", str(tmp_path / "m.jsonl"), "--dataset", "no-such-dataset",
                 "-o", str(tmp_path / "new.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "no FiftyOne dataset named 'no-such-dataset'" in err and dataset_name in err
