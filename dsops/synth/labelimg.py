"""LabelImg-identical annotation files (Pascal VOC XML and YOLO txt + classes.txt).

Interim writers inside synth until dsops.formats.voc/yolo land; they reproduce LabelImg's own output:
VOC from libs/pascal_voc_io.py (lxml pretty print with tabs, no XML declaration, integer corners with
xmin/ymin clamped to >= 1, its `truncated` rule), YOLO from libs/yolo_io.py ("%d %.6f %.6f %.6f %.6f").
"""
from __future__ import annotations

import os
from xml.sax.saxutils import escape

from dsops.core.io import atomic_write_text
from dsops.core.types import Box


def voc_xml(image_path: str, width: int, height: int, boxes: list[Box], names: list[str], depth: int = 3) -> str:
    folder = os.path.basename(os.path.dirname(image_path))
    lines = ["<annotation>", f"\t<folder>{escape(folder)}</folder>",
             f"\t<filename>{escape(os.path.basename(image_path))}</filename>",
             f"\t<path>{escape(image_path)}</path>", "\t<source>", "\t\t<database>Unknown</database>", "\t</source>",
             "\t<size>", f"\t\t<width>{width}</width>", f"\t\t<height>{height}</height>", f"\t\t<depth>{depth}</depth>",
             "\t</size>", "\t<segmented>0</segmented>"]
    for b in boxes:
        # LabelImg stores integer canvas points and clamps the minimum corner to 1.
        xmin, ymin = max(1, int(round(b.x1))), max(1, int(round(b.y1)))
        xmax, ymax = int(round(b.x2)), int(round(b.y2))
        truncated = int(ymax == height or ymin == 1 or xmax == width or xmin == 1)
        lines += ["\t<object>", f"\t\t<name>{escape(names[b.cls])}</name>", "\t\t<pose>Unspecified</pose>",
                  f"\t\t<truncated>{truncated}</truncated>", f"\t\t<difficult>{int(b.difficult)}</difficult>",
                  "\t\t<bndbox>", f"\t\t\t<xmin>{xmin}</xmin>", f"\t\t\t<ymin>{ymin}</ymin>",
                  f"\t\t\t<xmax>{xmax}</xmax>", f"\t\t\t<ymax>{ymax}</ymax>", "\t\t</bndbox>", "\t</object>"]
    lines.append("</annotation>")
    return "\n".join(lines) + "\n"


def yolo_txt(width: int, height: int, boxes: list[Box]) -> str:
    return "".join("%d %.6f %.6f %.6f %.6f\n" % (b.cls, *b.cxcywh_norm(width, height)) for b in boxes)


def write_voc(path, image_path: str, width: int, height: int, boxes: list[Box], names: list[str]) -> None:
    atomic_write_text(path, voc_xml(image_path, width, height, boxes, names))


def write_yolo(path, width: int, height: int, boxes: list[Box]) -> None:
    atomic_write_text(path, yolo_txt(width, height, boxes))


def write_classes(path, names: list[str]) -> None:
    atomic_write_text(path, "".join(f"{n}\n" for n in names))
