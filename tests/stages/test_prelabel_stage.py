"""pipelines/labelling-loop.yaml on a copy in tmp_path, shrunk: a tiny model trains one epoch on a few labelled
frames, the prelabel stage writes a LabelImg folder for the new frames, and the re-ingest reports every box's origin."""
from __future__ import annotations

import json
from pathlib import Path

import yaml

from dsops.cli import main
from dsops.core.manifest import Manifest
from dsops.prelabel import SIDECAR_NAME

LOOP = Path(__file__).resolve().parents[2] / "pipelines" / "labelling-loop.yaml"


def test_labelling_loop_pipeline_runs_small(tmp_path, capsys, one_torch_thread):
    doc = yaml.safe_load(LOOP.read_text())
    st = doc["stages"]
    for name, n in (("labelled", 12), ("new_frames", 5)):
        st[name]["params"].update(num_images=n, image_size=[160, 120], width_px=[8, 40])
    st["train"]["params"].update(imgsz=64, epochs=1, batch=4, nbs=4, val_interval=1, close_mosaic=0,
                                 warmup_epochs=0, workers=0, threads=1, precision="fp32")
    st["prelabel"]["params"].update(conf=0.0, max_det=2)     # an untrained model: keep its best guesses
    path = tmp_path / "pipelines" / "labelling-loop.yaml"
    path.parent.mkdir()
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    work = tmp_path / "work"
    assert main(["run", str(path), "--workdir", str(work), "--json"]) == 0
    out = capsys.readouterr().out
    # the trainer prints its progress lines on stdout even under `dsops run --json` (not this stage's doing)
    run = json.loads(out[out.index("\n{\n") + 1:] if not out.startswith("{") else out)
    summary = {s["name"]: s for s in run["stages"]}
    pre = summary["prelabel"]["summary"]
    assert pre["images"] == 5 and pre["boxes"] <= 10 and pre["format"] == "voc"
    folder = work / "prelabel" / "dataset"
    assert (folder / SIDECAR_NAME).is_file() and len(list(folder.glob("*.xml"))) == 5
    assert all(p.is_symlink() for p in folder.glob("*.jpg"))
    xml = next(folder.glob("*.xml")).read_text()
    assert f"<path>{folder.resolve()}" in xml or f"<path>{folder}" in xml     # the final folder, not the staging one
    report = json.loads((work / "reingest" / "report.json").read_text())
    c = report["review"]["counts"]
    assert c["files_unreviewed"] == 5 and c["files_reviewed"] == 0 and c["boxes_model"] == pre["boxes"]
    m = Manifest.read(work / "reingest" / "manifest.jsonl")
    assert len(m) == 17 and m.meta["ingest"]["review"] == c
    new = [s for s in m.samples if s.source == "prelabelled"]
    assert all("prelabel:unreviewed" in s.tags for s in new)
    assert all(b.source == "model" and b.score is not None for s in new for b in s.boxes)
    # unchanged: nothing reruns
    assert main(["run", str(path), "--workdir", str(work), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert {s["status"] for s in again["stages"]} == {"skipped"}
