"""Ingest end to end: several sources and subsets in one manifest, the class map, config files, the CLI, and a
report that balances and matches its schema on a dataset full of problems."""
import json
from pathlib import Path

import pytest

from dsops.cli import main
from dsops.core import Manifest
from dsops.core.errors import UsageError
from dsops.core.schema import validate as schema_validate
from dsops.ingest import ClassMap, SourceSpec, ingest
from dsops.ingest import config as ingest_config


@pytest.fixture
def two_sources(tmp_path, make_image, yolo_ds, voc_xml):
    gen = yolo_ds({"g1": "0 0.5 0.5 0.2 0.2", "g2": "0 0.3 0.3 0.1 0.1"}, classes="Drone", root=tmp_path / "gen")
    custom = tmp_path / "custom"
    make_image(custom / "c1.jpg")
    (custom / "c1.xml").write_text(voc_xml("c1.jpg", boxes=[("drone1", 1, 1, 20, 20), ("drone3", 30, 5, 60, 40)]))
    make_image(custom / "c2.jpg")
    (custom / "c2.xml").write_text(voc_xml("c2.jpg", boxes=[("drone2", 1, 1, 20, 20)]))
    return gen, custom


def test_two_subsets_in_one_manifest_with_a_class_map(two_sources):
    gen, custom = two_sources
    cmap = ClassMap(rename={"Drone": "drone"}, merge={"drone": ["drone1", "drone2", "drone3"]})
    m, r = ingest([SourceSpec(**gen, subset="generalization"), SourceSpec(str(custom), subset="custom")],
                  name="both", class_map=cmap, progress=False)
    assert r.balanced and r.errors == 0 and m.classes == ["drone"]
    assert [s.source for s in m.samples] == ["gen", "gen", "custom", "custom"]
    assert len(m.select(subset="custom")) == 2 and len(m.select(subset="generalization")) == 2
    assert sum(len(s.boxes) for s in m.samples) == 5
    assert {s.format for s in m.sources} == {"yolo", "voc"}  # auto-detected
    assert m.meta["ingest"]["config"]["class_map"]["merge"] == {"drone": ["drone1", "drone2", "drone3"]}
    assert {k: (v["subset"], v["images"]["accepted"], v["boxes"]["kept"]) for k, v in r.by_source.items()} == {
        "gen": ("generalization", 2, 2), "custom": ("custom", 2, 3)}
    schema_validate(r.to_dict(), "validation-report")


def test_report_balances_on_a_dataset_full_of_problems(yolo_ds, tmp_path):
    spec = yolo_ds({"ok": "0 0.5 0.5 0.2 0.2", "bg": None, "bad": "0 0.5 0.5 0.2\n0 0.5 0.5 0.2 0.2",
                    "out": "0 0.5 0.5 0.2 0.2\n0 1.4 0.5 0.2 0.2", "clip": "0 0.9005 0.5 0.2 0.2",
                    "dup": "0 0.5 0.5 0.2 0.2\n0 0.5 0.5 0.2 0.2", "id": "7 0.5 0.5 0.2 0.2"})
    (Path(spec["path"]) / "orphan.txt").write_text("0 0.5 0.5 0.2 0.2")
    cut = Path(spec["images"]) / "bad.jpg"
    cut.write_bytes(cut.read_bytes()[:100])
    m, r = ingest([SourceSpec(**spec)], name="messy", progress=False)
    c = r.counts()
    assert c["images"]["seen"] == 7 == c["images"]["accepted"] + c["images"]["quarantined"]
    assert c["boxes"]["seen"] == 10 == c["boxes"]["kept"] + c["boxes"]["dropped"]
    assert c["images"]["quarantined"] == 3 and {q.image for q in r.quarantined} == {
        "images/bad.jpg", "images/out.jpg", "images/id.jpg"}
    assert set(next(q for q in r.quarantined if q.image == "images/bad.jpg").reasons) == {
        "image-truncated", "annotation-malformed"}
    assert c["boxes"]["dropped_by_reason"] == {"annotation-malformed": 1, "image-quarantined": 2,
                                               "box-outside-image": 1, "box-duplicate": 1,
                                               "class-id-out-of-range": 1, "annotation-without-image": 1}
    assert len(m.samples) == c["images"]["accepted"] == 4 and r.balanced
    d = r.to_dict()
    schema_validate(d, "validation-report")
    assert d["balanced"] is True and d["manifest_version"] == m.content_hash()


def test_manifest_validates_against_its_schema_and_source_files_are_untouched(two_sources, tmp_path):
    gen, custom = two_sources
    before = {p: p.read_bytes() for p in Path(custom).rglob("*") if p.is_file()}
    m, r = ingest([SourceSpec(str(custom), "voc", "custom")], name="c", progress=False)
    m.write(tmp_path / "m.jsonl")
    lines = (tmp_path / "m.jsonl").read_text().splitlines()
    for line in lines:
        schema_validate(json.loads(line), "manifest")
    assert before == {p: p.read_bytes() for p in Path(custom).rglob("*") if p.is_file()}


def test_config_file_relative_paths_and_schema_errors(two_sources, tmp_path):
    gen, custom = two_sources
    cfg = tmp_path / "ingest.yaml"
    cfg.write_text("name: both\nsources:\n  - path: custom\n    subset: custom\n"
                   "  - path: gen/labels\n    images: gen/images\n    subset: generalization\n"
                   "class_map:\n  rename: {Drone: drone}\n  merge: {drone: [drone1, drone2, drone3]}\n")
    c = ingest_config.load(cfg)
    assert c.sources[1].images == str(tmp_path / "gen" / "images")
    cfg.write_text("sources:\n  - path: custom\n    subst: custom\n")
    with pytest.raises(UsageError, match="did you mean 'subset'") as e:
        ingest_config.load(cfg)
    assert e.value.line == 3


def test_bad_subset_and_unknown_format_are_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="subset"):
        SourceSpec(str(tmp_path), subset="train")
    with pytest.raises(UsageError, match="did you mean 'yolo'"):
        ingest([SourceSpec(str(tmp_path), "yolov")], name="x", progress=False)


def test_cli_ingest_validate_convert(two_sources, tmp_path, capsys):
    gen, custom = two_sources
    out = tmp_path / "out" / "m.jsonl"
    assert main(["ingest", gen["path"], "--images", gen["images"], "--subset", "generalization",
                 "-o", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["images"]["accepted"] == 2 and doc["balanced"] and Path(doc["report"]).is_file()
    assert Manifest.read(out).name == "gen"
    assert main(["validate", str(out)]) == 0
    assert main(["convert", str(out), "--to", "ultralytics", str(tmp_path / "ul"), "--images", "symlink"]) == 0
    assert (tmp_path / "ul" / "data.yaml").is_file()
    # a broken image makes validate fail (exit 1) and names the code
    img = Path(gen["images"]) / "g1.jpg"
    img.write_bytes(img.read_bytes()[:50])
    capsys.readouterr()
    assert main(["validate", str(out)]) == 1
    assert "image-changed" in capsys.readouterr().out
    assert main(["ingest", "--config", str(tmp_path / "nope.yaml"), "-o", str(out)]) == 2


def test_report_schema_lists_exactly_the_codes():
    schema = json.loads((Path(__file__).resolve().parents[2] / "schemas" / "validation-report.schema.json").read_text())
    from dsops.ingest import CODES

    assert schema["$defs"]["finding"]["properties"]["code"]["enum"] == sorted(CODES)


def test_class_map_yaml(tmp_path, two_sources):
    gen, custom = two_sources
    cm = tmp_path / "classmap.yaml"
    cm.write_text("rename: {Drone: drone}\nmerge:\n  drone: [drone1, drone2, drone3]\n")
    out = tmp_path / "all.jsonl"
    assert main(["ingest", str(custom), "--class-map", str(cm), "-o", str(out)]) == 0
    assert Manifest.read(out).classes == ["drone"]
    cm.write_text("rename: {Drone: drone}\ndorp: [bird]\n")
    with pytest.raises(UsageError, match="did you mean 'drop'") as e:
        ClassMap.load(cm)
    assert e.value.line == 2
    with pytest.raises(UsageError, match="both drops and maps"):
        ClassMap(rename={"a": "b"}, drop=["a"])
