"""A real DVC-tracked dataset (cache.type symlink: every file a link into .dvc/cache): ingest, split, train a step.

Needs the `dvc` test extra; no remote, no network (analytics off)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("dvc", reason="the dvc test extra is not installed (pip install -e '.[test]')")

from dsops.cli import main  # noqa: E402
from dsops.core import Manifest  # noqa: E402


def _dvc(cwd: Path, *args: str) -> str:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "DVC_IGNORE_UPDATER": "1"}
    done = subprocess.run([sys.executable, "-m", "dvc", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, f"dvc {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="module")
def dvc_project(synth_dataset, tmp_path_factory):
    """proj/data/{images,annotations} (24 synthetic images, LabelImg VOC) tracked by DVC with symlinked files."""
    proj = tmp_path_factory.mktemp("dvc") / "proj"
    for sub in ("images", "annotations"):
        shutil.copytree(synth_dataset / sub, proj / "data" / sub)
    _dvc(proj, "init", "--no-scm")
    _dvc(proj, "config", "core.analytics", "false")
    _dvc(proj, "config", "cache.type", "symlink")
    _dvc(proj, "add", "data/images", "data/annotations")
    return proj


def test_dvc_symlinked_dataset_ingests_splits_and_trains(dvc_project, synth_dataset, tmp_path, capsys):
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    data = dvc_project / "data"
    jpgs = sorted((data / "images").glob("*.jpg"))
    cache = os.path.realpath(dvc_project / ".dvc" / "cache")
    assert len(jpgs) == 24 and all(p.is_symlink() and os.path.realpath(p).startswith(cache) for p in jpgs)

    m_path = tmp_path / "m.jsonl"
    assert main(["ingest", str(data / "annotations"), "--images", str(data / "images"), "--subset", "custom",
                 "--name", "dvc", "-o", str(m_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["images"]["accepted"] == 24 and doc["findings"]["error"] == 0
    # the same files, plain copies under the same folder name: the same dataset version
    plain = tmp_path / "plain" / "data"
    shutil.copytree(synth_dataset / "images", plain / "images")
    shutil.copytree(synth_dataset / "annotations", plain / "annotations")
    assert main(["ingest", str(plain / "annotations"), "--images", str(plain / "images"), "--subset", "custom",
                 "--name", "dvc", "-o", str(tmp_path / "plain.jsonl"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["version"] == doc["version"]
    m = Manifest.read(m_path)
    assert {s.image for s in m.samples} == {f"images/{p.name}" for p in jpgs}  # as named, not .dvc/cache/...

    cfg = tmp_path / "split.yaml"
    cfg.write_text("subsets: {custom: {test: 0.2, val: 0.2}}\n")
    s_path = tmp_path / "split.jsonl"
    assert main(["split", str(m_path), "-o", str(s_path), "--config", str(cfg), "--cache", ""]) == 0
    splits = {s.split for s in Manifest.read(s_path)}
    assert splits == {"train", "val", "test"}

    tiny = TrainConfig(model="yolo11n", imgsz=64, epochs=1, batch=4, nbs=4, max_train_images=4, workers=0,
                       threads=1, warmup_epochs=0, close_mosaic=0, precision="fp32", plots=False, seed=0)
    summary = train(tiny, s_path, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "last.pt").is_file() and summary["final"] is not None

    _dvc(dvc_project, "status")  # dsops wrote nothing into the tracked folders
    assert not any(p.name.endswith(".tmp") for p in data.rglob("*"))


def test_a_dvc_link_whose_cache_object_is_gone_is_a_finding(dvc_project, tmp_path):
    from dsops.ingest import SourceSpec, ingest

    data = dvc_project / "data"
    victim = sorted((data / "images").glob("*.jpg"))[0]
    obj = Path(os.path.realpath(victim))
    held = obj.read_bytes()
    obj.chmod(0o644)
    obj.unlink()
    try:
        m, r = ingest([SourceSpec(str(data / "annotations"), "voc", images=str(data / "images"))], name="d",
                      progress=False)
        (q,) = r.quarantined
        assert q.image == f"images/{victim.name}" and q.reasons == ["link-dangling"] and r.balanced
        (f,) = [f for _, f in r.findings if f.code == "link-dangling"]
        assert "dvc checkout" in f.fix
    finally:
        obj.write_bytes(held)


def test_the_dvc_hash_of_each_tracked_folder_is_recorded_as_provenance(dvc_project, tmp_path):
    import yaml

    from dsops.ingest import SourceSpec, ingest

    data = dvc_project / "data"
    m, _ = ingest([SourceSpec(str(data / "annotations"), "voc", images=str(data / "images"))], name="d",
                  progress=False)
    want = {k: yaml.safe_load((data / f"{k}.dvc").read_text())["outs"][0]["md5"] for k in ("images", "annotations")}
    assert m.sources[0].dvc == want and all(v.endswith(".dir") for v in want.values())
    m.write(tmp_path / "m.jsonl")
    assert Manifest.read(tmp_path / "m.jsonl").sources[0].dvc == want
