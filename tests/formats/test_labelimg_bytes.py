"""LabelImg 1.8.6 files: the writers reproduce them byte for byte and the readers turn them into the same boxes.

The reference files in data/labelimg/ were produced with LabelImg's own serialization calls (see its README)."""
from pathlib import Path

from dsops.core.types import Box
from dsops.formats import createml, voc, yolo
from dsops.ingest import SourceSpec, ingest

REF = Path(__file__).parent / "data" / "labelimg"
CLASSES = ["drone", "drone1", "drone2"]
BOXES_A = [Box(0, 10, 20, 100, 80), Box(2, 300, 1, 390, 50, difficult=True), Box(0, 1, 100, 40, 280)]


def test_voc_writer_is_byte_exact():
    kw = dict(width=390, height=280, classes=CLASSES, folder="images")
    assert voc.to_bytes(filename="a.jpg", path="/home/annotator/data/images/a.jpg", boxes=BOXES_A, **kw) \
        == (REF / "a.xml").read_bytes()
    assert voc.to_bytes(filename="empty.jpg", path="/home/annotator/data/images/empty.jpg", boxes=[], **kw) \
        == (REF / "empty.xml").read_bytes()
    # verified attribute, depth 1 (grayscale), XML escaping and non-ASCII text
    assert voc.to_bytes(filename="b.png", folder="imgs", path="/home/annotator/data/imgs/b.png", width=80,
                        height=64, depth=1, verified=True, boxes=[Box(0, 5, 6, 70, 60, difficult=True)],
                        classes=["drône & <x>"]) == (REF / "b.xml").read_bytes()


def test_voc_writer_applies_labelimg_integer_rule():
    # LabelImg stores int() of each corner with xmin/ymin clamped to >= 1 and derives `truncated` from them
    xml = voc.to_bytes(filename="x.jpg", width=100, height=50, boxes=[Box(0, 0.4, 3.9, 20.7, 30.2)],
                       classes=["drone"]).decode()
    assert "<xmin>1</xmin>" in xml and "<ymin>3</ymin>" in xml and "<xmax>20</xmax>" in xml
    assert "<truncated>1</truncated>" in xml


def test_yolo_and_createml_writers_are_byte_exact():
    assert yolo.to_text(BOXES_A, 390, 280) == (REF / "a.txt").read_text()
    cml_boxes = [Box(0, 10.0, 20.0, 100.0, 80.0), Box(2, 300.5, 1.25, 390.0, 50.0), Box(0, 1, 100, 40, 280)]
    assert createml.to_text([createml.item("a.jpg", cml_boxes, CLASSES)]) == (REF / "a.json").read_text()


def test_classes_file_is_byte_exact(tmp_path):
    yolo.write_classes(tmp_path / "classes.txt", CLASSES)
    assert (tmp_path / "classes.txt").read_bytes() == (REF / "classes.txt").read_bytes()


def _ingest_ref(tmp_path, make_image, fmt, files):
    tmp_path.mkdir()
    for f in files:
        (tmp_path / f).write_bytes((REF / f).read_bytes())
    make_image(tmp_path / "a.jpg", 390, 280)
    m, r = ingest([SourceSpec(str(tmp_path), fmt)], name="ref", progress=False)
    assert r.balanced and not r.quarantined
    return m


def test_the_three_labelimg_formats_read_to_the_same_boxes(tmp_path, make_image):
    got = {}
    for fmt, files in {"voc": ["a.xml"], "yolo": ["a.txt", "classes.txt"], "createml": ["a.json"]}.items():
        m = _ingest_ref(tmp_path / fmt, make_image, fmt, files)
        (s,) = m.samples
        got[fmt] = [(m.classes[b.cls], *(round(v, 3) for v in b.xyxy)) for b in s.boxes]
    expected = [(CLASSES[b.cls], *map(float, b.xyxy)) for b in BOXES_A]
    assert got["voc"] == got["yolo"] == expected
    assert got["createml"] == [("drone", 10, 20, 100, 80), ("drone2", 300.5, 1.25, 390, 50),
                               ("drone", 1, 100, 40, 280)]


def test_voc_flags_survive_and_yolo_round_trips_byte_exact(tmp_path, make_image):
    m = _ingest_ref(tmp_path / "voc", make_image, "voc", ["a.xml"])
    boxes = m.samples[0].boxes
    assert [b.difficult for b in boxes] == [False, True, False]
    assert [b.truncated for b in boxes] == [False, True, True]
    # written back the LabelImg way, the file is the one we read
    names = [m.classes[b.cls] for b in boxes]
    assert voc.to_bytes(filename="a.jpg", folder="images", path="/home/annotator/data/images/a.jpg", width=390,
                        height=280, boxes=boxes, classes=m.classes) == (REF / "a.xml").read_bytes()
    assert names == ["drone", "drone2", "drone"]
    m = _ingest_ref(tmp_path / "yolo", make_image, "yolo", ["a.txt", "classes.txt"])
    assert yolo.to_text(m.samples[0].boxes, 390, 280) == (REF / "a.txt").read_text()
    assert m.classes == CLASSES  # classes.txt order is kept, unused drone1 included
