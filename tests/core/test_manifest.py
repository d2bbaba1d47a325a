import json

import pytest

from dsops.core import Box, DataError, Manifest, Sample, Source
from dsops.core.schema import validate


def _manifest(tmp_path):
    src = Source("s", str(tmp_path), "yolo", "generalization")
    samples = [Sample(f"img{i}.jpg", f"{i:064x}", 640, 480, (Box(0, 1, 2.5, 30, 40),), "s", f"img{i}.txt")
               for i in range(3)]
    return Manifest("demo", ["drone"], [src], samples)


def test_round_trip_keeps_every_field_and_hash(tmp_path):
    m = _manifest(tmp_path)
    path = tmp_path / "m.jsonl"
    version = m.write(path)
    back = Manifest.read(path)
    assert back.samples == m.samples and back.classes == m.classes and back.content_hash() == version


def test_hash_ignores_location_but_not_boxes(tmp_path):
    m = _manifest(tmp_path)
    moved = Manifest(m.name, m.classes, [Source("s", "/elsewhere", "yolo", "generalization")], m.samples)
    assert moved.content_hash() == m.content_hash()
    edited = m.with_samples([m.samples[0].replace(boxes=[Box(0, 1, 2.5, 30, 41)])] + m.samples[1:])
    assert edited.content_hash() != m.content_hash()


def test_hand_edit_is_detected(tmp_path):
    path = tmp_path / "m.jsonl"
    _manifest(tmp_path).write(path)
    lines = path.read_text().splitlines()
    lines[1] = lines[1].replace('"width": 640', '"width": 641')
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match="content hash"):
        Manifest.read(path)


def test_written_lines_match_the_schema(tmp_path):
    path = tmp_path / "m.jsonl"
    _manifest(tmp_path).write(path)
    for line in path.read_text().splitlines():
        validate(json.loads(line), "manifest")
