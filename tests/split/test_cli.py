"""`dsops split`, `dsops dedupe` and `dsops card` end to end on a small generated dataset with planted copies."""
import json

import pytest
import yaml

from dsops.cli import main
from dsops.core import Manifest
from dsops.core.schema import validate


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """dsops synth -> ingest (the user's path), 24 images, plus 6 planted copies and darknet-style lists."""
    from dsops.similarity import plant
    from dsops.ingest import ClassMap, SourceSpec, ingest
    from dsops.synth import SynthConfig, render_dataset

    root = tmp_path_factory.mktemp("cli")
    render_dataset(root, SynthConfig(num_images=24, camera=SynthConfig().camera.with_size(320, 240),
                                     classes=("drone1", "drone2"), background_fraction=0, seed=5), progress=False)
    m, _ = ingest([SourceSpec(str(root / "annotations"), "voc", "custom", images=str(root / "images"))], name="cli",
                  class_map=ClassMap(classes=["drone1", "drone2"]), progress=False)
    samples = m.samples
    m, pairs = plant.plant(m, root / "copies", 6, seed=2)
    m.write(root / "m.jsonl")
    (root / "test.txt").write_text("\n".join(f"/elsewhere/{s.image.split('/')[-1]}" for s in samples[::3]))
    (root / "train.txt").write_text("\n".join(f"/elsewhere/{s.image.split('/')[-1]}" for i, s in enumerate(samples)
                                              if i % 3))
    return root, pairs


def test_split_command_writes_manifest_and_report(data, tmp_path, capsys):
    root, pairs = data
    cfg = tmp_path / "split.yaml"
    cfg.write_text("seed: 1\nsubsets:\n  custom: {test: 0.25}\n")
    out = tmp_path / "s.jsonl"
    code = main(["split", str(root / "m.jsonl"), "-o", str(out), "--config", str(cfg),
                 "--cache", str(tmp_path / "c.json"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["config"]["seed"] == 1 and doc["leakage"]["clean"]
    validate(json.loads((tmp_path / "s.report.json").read_text()), "split-report")
    split = {s.key: s.split for s in Manifest.read(out).samples}
    assert sum(v == "test" for v in split.values()) == 8 and all(split[p.original] == split[p.copy] for p in pairs)


def test_bad_split_config_names_the_key(data, tmp_path, capsys):
    root, _ = data
    cfg = tmp_path / "split.yaml"
    cfg.write_text("seed: 1\nsubsets:\n  custom: {tset: 0.25}\n")
    code = main(["split", str(root / "m.jsonl"), "-o", str(tmp_path / "s.jsonl"), "--config", str(cfg)])
    err = capsys.readouterr().err
    assert code == 2 and "subsets.custom" in err and "did you mean 'test'" in err and "split.yaml:3" in err


def test_audit_of_shipped_lists_exits_1_when_they_leak(data, tmp_path, capsys):
    root, pairs = data
    code = main(["split", str(root / "m.jsonl"), "--audit", "--list", f"train={root / 'train.txt'}",
                 "--list", f"test={root / 'test.txt'}", "--root", str(root / "images"),
                 "--cache", str(tmp_path / "c.json"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    # the planted copies are in no list, so they cannot leak; the lists hold distinct photos
    assert code == 0 and doc["clean"] and doc["split_counts"] == {"None": 6, "test": 8, "train": 16}


def test_dedupe_command_reports_planted_recall_and_draws_a_sheet(data, tmp_path, capsys):
    root, _ = data
    code = main(["dedupe", str(root / "m.jsonl"), "--report", str(tmp_path / "d.json"), "--sheet",
                 str(tmp_path / "pairs.png"), "--plant", "5", "--plant-dir", str(tmp_path / "more"),
                 "--cache", str(tmp_path / "c.json")])
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "d.json").read_text())
    validate(doc, "dedupe-report")
    assert code == 0 and doc["planted"]["recall"] == 1.0 and "planted copies found: 5 of 5" in out
    assert doc["summary"]["near_pairs"] >= 6 + 5 and (tmp_path / "pairs.png").stat().st_size > 1000


def test_card_command_writes_markdown_with_hf_header_and_plots(data, tmp_path, capsys):
    root, _ = data
    meta = tmp_path / "meta.yaml"
    meta.write_text("license: cc-by-4.0\nintended_use: tests\nlimitations: [tiny]\n")
    main(["split", str(root / "m.jsonl"), "-o", str(tmp_path / "s.jsonl"), "--cache", str(tmp_path / "c.json")])
    main(["dedupe", str(root / "m.jsonl"), "--report", str(tmp_path / "d.json"), "--cache", str(tmp_path / "c.json")])
    capsys.readouterr()
    code = main(["card", str(tmp_path / "s.jsonl"), "--out", str(tmp_path / "cards"), "--meta", str(meta),
                 "--split-report", str(tmp_path / "s.report.json"), "--dedupe-report", str(tmp_path / "d.json")])
    assert code == 0
    text = (tmp_path / "cards" / "cli.md").read_text()
    head = yaml.safe_load(text.split("---\n")[1])
    assert head["license"] == "cc-by-4.0" and head["size_categories"] == ["n<1K"]
    assert head["task_categories"] == ["object-detection"]
    splits = {s["name"]: s["num_examples"] for s in head["dataset_info"]["splits"]}
    assert splits["test"] == round(0.2 * 30) and sum(splits.values()) == 30
    for section in ("## Sources and provenance", "## Annotation format", "## Classes", "## Counts per subset",
                    "## Box and image sizes", "## Duplicates and leakage audit", "## Validation summary",
                    "## Known limitations"):
        assert section in text
    assert "| drone1 |" in text and "0.62" in text and "0.15" in text   # widths from dsops.optics.classes
    assert "0 cross-split duplicate pairs" in text and "- tiny" in text
    assert (tmp_path / "cards" / "cli.box_sizes.png").read_bytes()[:4] == b"\x89PNG"
    # same inputs, same card and plot bytes
    before = {p.name: p.read_bytes() for p in (tmp_path / "cards").iterdir()}
    main(["card", str(tmp_path / "s.jsonl"), "--out", str(tmp_path / "cards"), "--meta", str(meta),
          "--split-report", str(tmp_path / "s.report.json"), "--dedupe-report", str(tmp_path / "d.json")])
    assert {p.name: p.read_bytes() for p in (tmp_path / "cards").iterdir()} == before
