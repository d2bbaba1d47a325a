"""Builders for small crafted datasets (real image files, hand-written annotation files)."""
from pathlib import Path

import pytest


@pytest.fixture
def yolo_ds(tmp_path, make_image):
    """``yolo_ds({"a": "0 0.5 0.5 0.2 0.2", "b": None}, classes="drone\\n")``: images/<stem>.jpg (64x48) and,
    where the text is not None, labels/<stem>.txt; returns the SourceSpec arguments as a dict."""

    def build(labels: dict, classes: str = "drone\n", size=(64, 48), root: Path | None = None) -> dict:
        root = root or tmp_path / "ds"
        (root / "labels").mkdir(parents=True, exist_ok=True)
        (root / "labels" / "classes.txt").write_text(classes)
        for stem, text in labels.items():
            make_image(root / "images" / f"{stem}.jpg", *size)
            if text is not None:
                (root / "labels" / f"{stem}.txt").write_text(text)
        (root / "images").mkdir(parents=True, exist_ok=True)
        return {"path": str(root / "labels"), "format": "yolo", "images": str(root / "images")}

    return build


VOC_TEMPLATE = """<annotation>
\t<folder>images</folder>
\t<filename>{filename}</filename>
\t<path>/home/someone/images/{filename}</path>
\t<source>
\t\t<database>Unknown</database>
\t</source>
\t<size>
\t\t<width>{w}</width>
\t\t<height>{h}</height>
\t\t<depth>3</depth>
\t</size>
\t<segmented>0</segmented>
{objects}</annotation>
"""

VOC_OBJECT = """\t<object>
\t\t<name>{name}</name>
\t\t<pose>Unspecified</pose>
\t\t<truncated>0</truncated>
\t\t<difficult>{difficult}</difficult>
\t\t<bndbox>
\t\t\t<xmin>{x1}</xmin>
\t\t\t<ymin>{y1}</ymin>
\t\t\t<xmax>{x2}</xmax>
\t\t\t<ymax>{y2}</ymax>
\t\t</bndbox>
\t</object>
"""


@pytest.fixture
def voc_xml():
    """``voc_xml(filename, w, h, boxes=[(name, x1, y1, x2, y2)], difficult="0")``: the text of a LabelImg file."""

    def make(filename="a.jpg", w=64, h=48, boxes=(("drone", 5, 5, 30, 30),), difficult="0") -> str:
        objs = "".join(VOC_OBJECT.format(name=n, x1=a, y1=b, x2=c, y2=d, difficult=difficult)
                       for n, a, b, c, d in boxes)
        return VOC_TEMPLATE.format(filename=filename, w=w, h=h, objects=objs)

    return make
