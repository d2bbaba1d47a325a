"""pipelines/quickstart.yaml on a copy in tmp_path, shrunk to a few images.

The data stages (synth -> ingest -> validate, split -> curate) run for real; the copy leaves out training and
export, whose own tests cover them, so this stays a fast test of the runner's skip / rerun rules on the real file."""
from __future__ import annotations

import json
import re

import pytest

from .pipeline_toys import HERE
from dsops.cli import main
from dsops.core.manifest import Manifest

QUICKSTART = HERE.parents[1] / "pipelines" / "quickstart.yaml"
DATA_STAGES = ("synth", "ingest", "validate", "split", "curate")


def data_stages_only(text: str) -> str:
    """The pipeline text without the stage blocks (two-space-indented `name:` lines) that are not data stages."""
    blocks = re.split(r"(?m)^(?=  [a-z_]+:\s*$)", text)
    kept = [b for b in blocks if not re.match(r"  [a-z_]+:", b) or b.split(":")[0].strip() in DATA_STAGES]
    assert len(kept) == 1 + len(DATA_STAGES), "the quickstart lost one of its data stages"
    return "".join(kept)


@pytest.fixture
def quickstart(tmp_path):
    text = QUICKSTART.read_text()
    path = tmp_path / "pipelines" / "quickstart.yaml"
    path.parent.mkdir()
    # the real file, with fewer and smaller images so the test takes seconds
    shrunk = data_stages_only(text)
    for old, new in (("num_images: 1120", "num_images: 6\n      image_size: [160, 120]"),
                     ("width_px: [20, 150]", "width_px: [8, 40]")):
        assert old in shrunk, f"the quickstart no longer says {old!r}: update this test"
        shrunk = shrunk.replace(old, new)
    path.write_text(shrunk)
    return path


def dsops_run(path, capsys, *extra) -> tuple[int, dict]:
    code = main(["run", str(path), "--workdir", str(path.parent.parent / "work"), "--json", *extra])
    return code, json.loads(capsys.readouterr().out)


def statuses(doc) -> dict:
    return {s["name"]: s["status"] for s in doc["stages"] if s["name"] in DATA_STAGES}


def only(changed: set, yes: str, no: str) -> dict:
    return {name: yes if name in changed else no for name in DATA_STAGES}


def edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_quickstart_runs_then_skips_then_reruns_only_what_an_edit_touches(quickstart, capsys):
    code, doc = dsops_run(quickstart, capsys)
    assert code == 0 and statuses(doc) == only(set(DATA_STAGES), "ran", "")
    work = quickstart.parent.parent / "work"
    manifest = Manifest.read(work / "ingest" / "manifest.jsonl")
    assert len(manifest) == 6 and manifest.classes == ["drone1", "drone2", "drone3"]
    assert manifest.sources[0].root == str(work / "synth" / "dataset")   # the final place, not the staging one
    assert json.loads((work / "validate" / "report.json").read_text())["counts"]["findings"]["error"] == 0

    code, doc = dsops_run(quickstart, capsys)
    assert code == 0 and set(statuses(doc).values()) == {"skipped"}

    edit(quickstart, "max_errors: 0", "max_errors: 3")
    code, doc = dsops_run(quickstart, capsys, "--dry-run")
    assert statuses(doc) == only({"validate"}, "would-run", "would-skip")
    assert doc["stages"][2]["reasons"] == ["params changed (max_errors: 0 -> 3)"]
    code, doc = dsops_run(quickstart, capsys)
    assert statuses(doc) == only({"validate"}, "ran", "skipped")

    edit(quickstart, "custom: {test: 0.43, val: 0.1}", "custom: {test: 0.2, val: 0.1}")
    code, doc = dsops_run(quickstart, capsys)
    assert statuses(doc) == only({"split", "curate"}, "ran", "skipped")
    assert doc["stages"][4]["reasons"] == ["input manifest changed", "input split_report changed"]

    edit(quickstart, "seed: 0", "seed: 1")
    code, doc = dsops_run(quickstart, capsys)
    assert code == 0 and set(statuses(doc).values()) == {"ran"}


def test_a_tampered_output_is_noticed_and_rebuilt(quickstart, capsys):
    dsops_run(quickstart, capsys)
    image = sorted((quickstart.parent.parent / "work" / "synth" / "dataset" / "images").iterdir())[0]
    good = image.read_bytes()
    image.write_bytes(good[:200])
    code, doc = dsops_run(quickstart, capsys)
    assert code == 0 and statuses(doc) == only({"synth"}, "ran", "skipped")
    assert doc["stages"][0]["reasons"] == ["output dataset changed since it was written"]
    assert image.read_bytes() == good


def test_validate_gate_fails_the_run_with_the_findings_and_keeps_the_old_report(tmp_path, capsys):
    import cv2
    import numpy as np

    from dsops.core.types import Sample, Source

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((8, 8, 3), np.uint8))
    from dsops.core.io import sha256_file

    def write_manifest(image):
        Manifest("m", ["drone"], [Source("s", str(tmp_path), "voc")],
                 [Sample(image, sha256_file(tmp_path / "a.png"), 8, 8, source="s")]).write(tmp_path / "m.jsonl")

    write_manifest("a.png")
    pipe = tmp_path / "pipelines" / "p.yaml"
    pipe.parent.mkdir()
    pipe.write_text("stages:\n  validate: {inputs: {manifest: ../m.jsonl}}\n")
    code, doc = dsops_run(pipe, capsys)
    assert code == 0 and statuses(doc) == {"validate": "ran"}
    report = (tmp_path / "work" / "validate" / "report.json").read_text()

    write_manifest("gone.png")
    code, doc = dsops_run(pipe, capsys)
    assert code == 1 and doc["status"] == "failed" and doc["stages"][0]["reasons"] == ["input manifest changed"]
    assert "validation found 1 errors" in doc["stages"][0]["error"] and "image-missing" in doc["stages"][0]["error"]
    assert (tmp_path / "work" / "validate" / "report.json").read_text() == report


def test_ingest_refuses_a_source_path_outside_its_input(tmp_path):
    from dsops.core.errors import UsageError
    from dsops.stages.ingest import source_specs

    (tmp_path / "data" / "ann").mkdir(parents=True)
    specs = source_specs({"d": {"annotations": "ann", "images": "imgs"}}, {"d": tmp_path / "data"})
    assert specs[0].path == str(tmp_path / "data" / "ann") and specs[0].name == "d"
    with pytest.raises(UsageError, match=r"sources.d.images: '../elsewhere' leads outside the input"):
        source_specs({"d": {"images": "../elsewhere"}}, {"d": tmp_path / "data"})
    with pytest.raises(UsageError, match="names 'e', which is not an input"):
        source_specs({"e": {}}, {"d": tmp_path / "data"})


def test_ingest_stage_takes_split_folders_and_stops_the_run_when_nothing_is_accepted(tmp_path, capsys):
    import cv2
    import numpy as np

    data = tmp_path / "labelimg"
    for split in ("train", "val"):
        (data / split).mkdir(parents=True)
        cv2.imwrite(str(data / split / f"{split}.jpg"), np.full((24, 32, 3), 40 if split == "train" else 90, np.uint8))
        (data / split / f"{split}.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (data / "classes.txt").write_text("drone\n")
    pipe = tmp_path / "pipelines" / "p.yaml"
    pipe.parent.mkdir()
    pipe.write_text("stages:\n  ingest:\n    inputs: {li: ../labelimg}\n"
                    "    params: {name: li, follow_links: true, sources: {li: {subset: custom}}}\n"
                    "  split:\n    inputs: {manifest: ingest.manifest}\n"
                    "    params: {keep: true, near_duplicates: {enabled: false}, cache: null}\n")
    code, doc = dsops_run(pipe, capsys)
    assert code == 0, doc
    m = Manifest.read(tmp_path / "work" / "ingest" / "manifest.jsonl")
    assert {s.key: s.split for s in m.samples} == {"li-train:train.jpg": "train", "li-val:val.jpg": "val"}
    kept = Manifest.read(tmp_path / "work" / "split" / "manifest.jsonl")
    assert {s.key: s.split for s in kept.samples} == {s.key: s.split for s in m.samples}

    for split in ("train", "val"):  # every image broken: the stage fails and no manifest replaces the old one
        (data / split / f"{split}.jpg").write_bytes(b"\xff\xd8\xff\xe0broken")
    code, doc = dsops_run(pipe, capsys)
    assert code == 1 and "no image was accepted (2 seen, 2 quarantined)" in doc["stages"][0]["error"]
    assert Manifest.read(tmp_path / "work" / "ingest" / "manifest.jsonl").version == m.version
