"""The split and curate stages in a real pipeline: ingest -> split -> curate, then a rerun skips them.

The images are rendered beforehand in this process with one worker: starting the synth stage's process pool
costs more than these 16 small frames take to draw."""
import json

import yaml

from dsops.cli import main
from dsops.core.manifest import Manifest
from dsops.core.schema import validate

PIPELINE = {
    "name": "curate-split",
    "stages": {
        "ingest": {"kind": "ingest", "inputs": {"synth": "dataset"},
                   "params": {"name": "tiny", "sources": {"synth": {"format": "voc", "subset": "custom",
                                                                    "annotations": "annotations",
                                                                    "images": "images"}},
                              "class_map": {"classes": ["drone1", "drone2", "drone3"]}}},
        "split": {"kind": "split", "inputs": {"manifest": "ingest.manifest"},
                  "params": {"seed": 0, "subsets": {"custom": {"test": 4, "val": 2}}}},
        "curate": {"kind": "curate", "inputs": {"manifest": "split.manifest", "split_report": "split.report"},
                   "params": {"card": {"title": "Tiny synthetic set", "license": "Apache-2.0",
                                       "limitations": ["synthetic renders"]}}},
    },
}


def _run(path, capsys, *extra):
    code = main(["run", str(path), "--workdir", str(path.parent / "work"), "--json", *extra])
    return code, json.loads(capsys.readouterr().out)


def test_split_and_curate_stages_run_then_skip(tmp_path, capsys):
    from dsops.synth import SynthConfig, render_dataset

    render_dataset(tmp_path / "dataset", SynthConfig(num_images=16, camera=SynthConfig().camera.with_size(160, 120),
                                                     classes=("drone1", "drone2", "drone3"), width_px=(8, 40),
                                                     seed=1), progress=False)
    path = tmp_path / "pipeline.yaml"
    path.write_text(yaml.safe_dump(PIPELINE, sort_keys=False))
    code, doc = _run(path, capsys)
    assert code == 0, doc
    work = tmp_path / "work"
    split = Manifest.read(work / "split" / "manifest.jsonl")
    assert sorted(s.split for s in split.samples).count("test") == 4
    assert sorted(s.split for s in split.samples).count("val") == 2
    report = json.loads((work / "split" / "report.json").read_text())
    validate(report, "split-report")
    validate(json.loads((work / "curate" / "dedupe.json").read_text()), "dedupe-report")
    card = (work / "curate" / "card" / "tiny.md").read_text()
    head = yaml.safe_load(card.split("---\n")[1])
    assert head["license"] == "Apache-2.0" and head["pretty_name"] == "Tiny synthetic set"
    assert {s["name"]: s["num_examples"] for s in head["dataset_info"]["splits"]} == {"train": 10, "val": 2, "test": 4}
    assert (work / "curate" / "card" / "tiny.box_sizes.png").stat().st_size > 1000
    assert (work / "cache" / "dedupe.json").is_file()   # hashes cached in the workdir for the next run
    code, doc = _run(path, capsys)
    assert code == 0 and {s["name"]: s["status"] for s in doc["stages"]}["curate"] == "skipped"
