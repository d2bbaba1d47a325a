"""Manifests that travel: moved trees, clones, relocated data, roots files, and one clear error for a lost root."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from dsops.cli import main
from dsops.core import Manifest
from dsops.core.errors import DataError


def _header(path: Path) -> dict:
    return json.loads(path.read_text().splitlines()[0])


def _ingest(data: Path, out: Path) -> None:
    assert main(["ingest", str(data / "annotations"), "--images", str(data / "images"), "--subset", "custom",
                 "--name", "travel", "-o", str(out)]) == 0


def _split(manifest: Path, out: Path) -> int:
    cfg = out.with_name("split.yaml")
    cfg.write_text("subsets: {custom: {test: 0.2, val: 0.2}}\n")
    return main(["split", str(manifest), "-o", str(out), "--config", str(cfg), "--cache", ""])


@pytest.fixture
def tree(synth_dataset, tmp_path):
    """tree/data/{images,annotations} (24 synthetic images, LabelImg VOC); the manifests go in tree/."""
    root = tmp_path / "tree"
    for sub in ("images", "annotations"):
        shutil.copytree(synth_dataset / sub, root / "data" / sub)
    return root


def test_a_moved_tree_splits_trains_and_exports(tree, tmp_path, capsys):
    from dsops.export.calibration import select
    from dsops.export.config import CalibConfig
    from dsops.export.inputs import prepare
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    _ingest(tree / "data", tree / "m.jsonl")
    assert _split(tree / "m.jsonl", tree / "s.jsonl") == 0
    stored = _header(tree / "m.jsonl")["sources"][0]
    assert (stored["root"], stored["root_base"]) == ("data", "manifest")  # relative: it lives under the manifest
    moved = tmp_path / "elsewhere" / "tree2"
    shutil.move(tree, moved)

    assert _split(moved / "m.jsonl", moved / "s2.jsonl") == 0      # the same split from the moved copy
    assert Manifest.read(moved / "s2.jsonl").version == Manifest.read(moved / "s.jsonl").version
    m = Manifest.read(moved / "s.jsonl")
    assert m.sources[0].root == str(moved / "data")
    tiny = TrainConfig(model="yolo11n", imgsz=64, epochs=1, batch=4, nbs=4, max_train_images=4, workers=0,
                       threads=1, warmup_epochs=0, close_mosaic=0, precision="fp32", plots=False)
    train(tiny, moved / "s.jsonl", moved / "runs" / "tiny", progress=False)
    assert (moved / "runs" / "tiny" / "last.pt").is_file()
    # the run folder travels with its manifest: `dsops eval RUN` finds the manifest again after another move
    again = tmp_path / "third-place"
    shutil.move(moved, again)
    capsys.readouterr()
    assert main(["eval", str(again / "runs" / "tiny"), "--split", "test", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["images"] == 5
    moved = again
    m = Manifest.read(moved / "s.jsonl")
    calib = select(m, CalibConfig(split="val", count=2, strategy="stratified"), 64)
    prepared = prepare(m, calib, 64, tmp_path / "calib", verify_sha256=True)
    assert len(prepared) == 2 and all(p.image.startswith(str(moved)) for p in prepared)


def test_a_cloned_repository_resolves_roots_against_its_project_root(tree, tmp_path):
    (tree / ".git").mkdir()  # a repository: manifests/ and data/ side by side
    _ingest(tree / "data", tree / "manifests" / "m.jsonl")
    stored = _header(tree / "manifests" / "m.jsonl")["sources"][0]
    assert (stored["root"], stored["root_base"]) == ("data", "project")
    clone = tmp_path / "clone"
    shutil.copytree(tree, clone)
    shutil.rmtree(tree)
    m = Manifest.read(clone / "manifests" / "m.jsonl")
    assert m.sources[0].root == str(clone / "data") and m.image_path(m.samples[0]).is_file()


def test_data_outside_manifest_and_project_stays_absolute_and_old_manifests_read(tree, tmp_path):
    _ingest(tree / "data", tmp_path / "manifests" / "m.jsonl")
    stored = _header(tmp_path / "manifests" / "m.jsonl")["sources"][0]
    assert stored["root"] == str(tree / "data") and "root_base" not in stored
    assert Manifest.read(tmp_path / "manifests" / "m.jsonl").sources[0].root == str(tree / "data")
    # a manifest written before relative roots: absolute root and no root_base even for data under it
    _ingest(tree / "data", tree / "m.jsonl")
    lines = (tree / "m.jsonl").read_text().splitlines()
    head = json.loads(lines[0])
    head["sources"][0].pop("root_base")
    head["sources"][0]["root"] = str(tree / "data")
    (tree / "old.jsonl").write_text("\n".join([json.dumps(head)] + lines[1:]) + "\n")
    old, new = Manifest.read(tree / "old.jsonl"), Manifest.read(tree / "m.jsonl")
    assert old.version == new.version and old.sources == new.sources


def test_moved_data_is_relocated_to_the_same_version_and_split(tree, tmp_path, capsys):
    manifests = tmp_path / "manifests"
    _ingest(tree / "data", manifests / "m.jsonl")
    assert _split(manifests / "m.jsonl", manifests / "s.jsonl") == 0
    before = Manifest.read(manifests / "s.jsonl")
    new_home = tmp_path / "mnt" / "data"
    shutil.move(tree / "data", new_home)
    capsys.readouterr()

    # a missing root: one clear error, exit 1, nothing written
    assert _split(manifests / "m.jsonl", manifests / "s-again.jsonl") == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "source 'data'" in err and str(tree / "data") in err
    assert f"dsops manifest relocate {manifests / 'm.jsonl'} --root data=NEW_DIR" in err
    assert "cannot be decoded" not in err and "WARN" not in err
    assert not (manifests / "s-again.jsonl").exists() and not (manifests / "s-again.report.json").exists()
    assert main(["validate", str(manifests / "m.jsonl")]) == 1
    assert capsys.readouterr().err.count("error:") == 1
    assert main(["manifest", "roots", str(manifests / "m.jsonl")]) == 1 and "MISSING" in capsys.readouterr().out

    # a wrong folder is refused, nothing written
    m_before = (manifests / "m.jsonl").read_bytes()
    assert main(["manifest", "relocate", str(manifests / "m.jsonl"), "--root", f"data={tmp_path}"]) == 1
    assert "nothing written" in capsys.readouterr().err and (manifests / "m.jsonl").read_bytes() == m_before
    assert main(["manifest", "relocate", str(manifests / "m.jsonl"), "--root", f"dat={new_home}"]) == 2
    assert "did you mean 'data'" in capsys.readouterr().err

    for name in ("m.jsonl", "s.jsonl"):
        assert main(["manifest", "relocate", str(manifests / name), "--root", f"data={new_home}",
                     "--check", "all"]) == 0
        assert "(unchanged)" in capsys.readouterr().out
    after = Manifest.read(manifests / "s.jsonl")
    assert after.version == before.version and after.sources[0].root == str(new_home)
    assert _split(manifests / "m.jsonl", manifests / "s-again.jsonl") == 0
    again = Manifest.read(manifests / "s-again.jsonl")
    assert again.version == before.version
    assert [(s.key, s.split) for s in again.samples] == [(s.key, s.split) for s in before.samples]


def test_a_roots_file_maps_sources_without_touching_the_manifest(tree, tmp_path, monkeypatch):
    manifests = tmp_path / "manifests"
    _ingest(tree / "data", manifests / "m.jsonl")
    shutil.move(tree / "data", tmp_path / "nas")
    written = (manifests / "m.jsonl").read_bytes()
    with pytest.raises(DataError, match="the folder does not exist"):
        m = Manifest.read(manifests / "m.jsonl")
        m.image_path(m.samples[0])
    (tmp_path / "dsops-roots.yaml").write_text("roots:\n  data: nas\n")  # found above the manifest
    m = Manifest.read(manifests / "m.jsonl")
    assert m.sources[0].root == str(tmp_path / "nas") and m.image_path(m.samples[0]).is_file()
    assert "mapped by" in m.origins["data"].describe()
    env_file = tmp_path / "team-roots.yaml"
    env_file.write_text(f"manifests:\n  travel: {{data: {tmp_path / 'nas'}}}\nroots:\n  data: /nowhere\n")
    monkeypatch.setenv("DSOPS_ROOTS", str(env_file))  # $DSOPS_ROOTS wins; per-manifest entries win over roots
    assert Manifest.read(manifests / "m.jsonl").sources[0].root == str(tmp_path / "nas")
    env_file.write_text("roots:\n  data: 3\n")
    with pytest.raises(Exception, match=r"team-roots.yaml:2: roots.data"):
        Manifest.read(manifests / "m.jsonl")
    assert (manifests / "m.jsonl").read_bytes() == written


def test_a_few_missing_images_stay_per_image_findings(tree, tmp_path):
    from dsops.ingest import validate

    _ingest(tree / "data", tree / "m.jsonl")
    gone = sorted((tree / "data" / "images").glob("*.jpg"))[:2]
    for p in gone:
        p.unlink()
    report = validate(Manifest.read(tree / "m.jsonl"), progress=False)
    assert report.count("image-missing") == 2 and report.images_accepted == 22
