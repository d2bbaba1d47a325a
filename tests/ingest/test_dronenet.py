"""DroneNet as published: 2664 images, 2664 boxes, the 53 edge boxes clipped with warnings, nothing lost."""
import json

import pytest

from dsops.core.schema import validate as schema_validate
from dsops.formats import darknet
from dsops.ingest import ClassMap, SourceSpec, ingest

pytestmark = pytest.mark.dronenet


@pytest.fixture(scope="module")
def ingested(dronenet):
    spec = SourceSpec(str(dronenet / "normalized-labels"), "yolo", "generalization", images=str(dronenet / "images"),
                      classes=str(dronenet / "drone.names"))
    return ingest([spec], name="dronenet", class_map=ClassMap(rename={"Drone": "drone"}), progress=False)


def test_normalized_labels_ingest_whole(ingested):
    m, r = ingested
    c = r.counts()
    assert c["images"] == {"seen": 2664, "accepted": 2664, "quarantined": 0, "background": 0, "duplicates": 0}
    assert c["boxes"]["seen"] == c["boxes"]["kept"] == 2664 and c["boxes"]["dropped"] == 0
    assert c["boxes"]["clipped"] == 53 and r.count("box-clipped") == 53 and r.balanced
    assert r.errors == 0 and r.warnings == 53
    assert m.classes == ["drone"] and {s.subset for s in m.samples} == {"generalization"}
    for s in m.samples:
        (b,) = s.boxes
        assert 0 <= b.x1 < b.x2 <= s.width and 0 <= b.y1 < b.y2 <= s.height
        assert s.image.startswith("images/") and s.annotation.startswith("normalized-labels/")


def test_report_matches_its_schema(ingested, tmp_path):
    m, r = ingested
    r.write(tmp_path / "report.json")
    schema_validate(json.loads((tmp_path / "report.json").read_text()), "validation-report")


def test_shipped_lists_resolve_by_name(dronenet):
    train, findings = darknet.read_list(dronenet / "train.txt", dronenet)
    test, _ = darknet.read_list(dronenet / "test.txt", dronenet)
    # the README's 2388 / 265 are `wc -l` counts; neither file ends with a newline, so each holds one entry more
    assert len(train) == 2389 and len(test) == 266
    assert all(p.is_file() and p.parent.name == "images" for p in train + test)
    assert len(set(train) | set(test)) == 2655  # disjoint; 9 of the 2664 images are in neither list
    (info,) = [f for f in findings if f.code == "layout-info"]
    assert "2389 of 2389" in info.message
