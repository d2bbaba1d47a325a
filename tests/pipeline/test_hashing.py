"""Content hashes of stage inputs/outputs: what changes them and what does not."""
from __future__ import annotations

import os

from dsops.core.manifest import Manifest
from dsops.core.types import Box, Sample, Source
from dsops.pipeline import hashing
from dsops.pipeline.hashing import HashCache, path_hash


def test_folder_hash_sees_content_names_and_new_files_but_reuses_cached_hashes(tmp_path, monkeypatch):
    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    (d / "a.txt").write_text("abc")
    (d / "sub" / "b.txt").write_text("xyz")
    cache = HashCache(tmp_path / "cache.json")
    first = path_hash(d, cache)
    assert first["type"] == "dir" and first["files"] == 2 and first["bytes"] == 6
    cache.save()

    calls = []
    real = hashing.sha256_file
    monkeypatch.setattr(hashing, "sha256_file", lambda p: calls.append(p) or real(p))
    cache = HashCache(tmp_path / "cache.json")
    assert path_hash(d, cache) == first and calls == []          # unchanged files are not read again

    (d / "a.txt").write_text("abd")                               # same size, new content
    st = (d / "a.txt").stat()
    os.utime(d / "a.txt", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000))
    assert path_hash(d, cache)["hash"] != first["hash"] and len(calls) == 1
    (d / "a.txt").write_text("abc")
    assert path_hash(d, cache)["hash"] == first["hash"]
    (d / "a.txt").rename(d / "c.txt")
    assert path_hash(d, cache)["hash"] != first["hash"]


def test_manifest_hashes_to_its_content_version_not_its_bytes(tmp_path):
    src = Source("s", str(tmp_path), "voc")
    m = Manifest("m", ["drone"], [src], [Sample("a.jpg", "0" * 64, 10, 10, (Box(0, 1, 1, 5, 5),), "s")])
    path = tmp_path / "m.jsonl"
    m.write(path)
    h = path_hash(path, HashCache())
    assert h == {"type": "manifest", "hash": m.content_hash()}
    Manifest("m", m.classes, [Source("s", "/moved", "voc")], m.samples, {"note": "new provenance"}).write(path)
    assert path_hash(path, HashCache()) == h                       # same data: downstream stays skipped
    m.with_samples([m.samples[0].replace(boxes=[Box(0, 1, 1, 6, 5)])]).write(path)
    assert path_hash(path, HashCache())["hash"] != h["hash"]


def test_code_versions_hash_dsops_sources_and_name_other_distributions():
    v = hashing.code_versions(("dsops.core.io", "dsops.core", "numpy", "cv2", "no_such_module_xyz"))
    assert len(v["dsops.core.io"]) == 64 and v["dsops.core"] != v["dsops.core.io"]
    assert v["numpy"].startswith("numpy ") and v["cv2"].startswith("opencv-python")
    assert v["no_such_module_xyz"] == "no_such_module_xyz not installed"
