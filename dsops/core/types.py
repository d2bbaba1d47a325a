"""The core records: a box, a source of images, a sample (one image with its boxes).

Box convention (the one every format converts to and from):
    x1, y1, x2, y2 are continuous pixel coordinates, origin at the top-left corner of the top-left pixel,
    x to the right, y down; x2 > x1, y2 > y1; width = x2 - x1, height = y2 - y1.
    A box covering the whole W x H image is (0, 0, W, H). YOLO's normalized cx, cy, w, h map to it by
    multiplying with W and H. LabelImg's VOC integers are read as these coordinates directly, as LabelImg
    itself reads and writes them (it clamps xmin/ymin to >= 1 when saving).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

SUBSETS = ("custom", "generalization")
SPLITS = ("train", "val", "test")
HEADS = ("rknn", "decoded")  # the exported detection heads: nine raw maps for the NPU, or decoded boxes + scores


def default_eval_split(splits) -> str:
    """The split a model is scored on when none is named: test, else val where the manifest has no test (an
    Ultralytics train/ + val/ layout). ``splits``: the splits the manifest's samples have."""
    return "test" if "test" in splits or "val" not in splits else "val"


@dataclass(frozen=True)
class Box:
    cls: int
    x1: float
    y1: float
    x2: float
    y2: float
    difficult: bool = False
    truncated: bool = False
    # Where the box came from, set on re-ingest of pre-labelled files (dsops.ingest.origins): "human" (drawn by
    # a person), "model" (written by `dsops prelabel`, unchanged; ``reviewed`` when a person saved or verified its
    # file, i.e. accepted it) or "model-edited" (a model box a person moved, resized or relabelled). ``score``:
    # the model's confidence for model boxes. None / unset for data that never went through pre-labelling.
    source: str | None = None
    score: float | None = None
    reviewed: bool = False

    @property
    def width(self) -> float:
        return self.x2 - self.x1

    @property
    def height(self) -> float:
        return self.y2 - self.y1

    @property
    def area(self) -> float:
        return max(self.width, 0.0) * max(self.height, 0.0)

    @property
    def xyxy(self) -> tuple[float, float, float, float]:
        return (self.x1, self.y1, self.x2, self.y2)

    def cxcywh_norm(self, img_w: int, img_h: int) -> tuple[float, float, float, float]:
        return ((self.x1 + self.x2) / 2 / img_w, (self.y1 + self.y2) / 2 / img_h, self.width / img_w, self.height / img_h)

    @classmethod
    def from_cxcywh_norm(cls, c: int, cx: float, cy: float, w: float, h: float, img_w: int, img_h: int, **flags) -> "Box":
        return cls(c, (cx - w / 2) * img_w, (cy - h / 2) * img_h, (cx + w / 2) * img_w, (cy + h / 2) * img_h, **flags)

    def clipped(self, img_w: int, img_h: int) -> "Box":
        return replace(self, x1=min(max(self.x1, 0.0), img_w), y1=min(max(self.y1, 0.0), img_h),
                       x2=min(max(self.x2, 0.0), img_w), y2=min(max(self.y2, 0.0), img_h))

    def to_dict(self) -> dict:
        d = {"cls": self.cls, "xyxy": [_num(v) for v in self.xyxy]}
        if self.difficult:
            d["difficult"] = True
        if self.truncated:
            d["truncated"] = True
        if self.source is not None:
            d["source"] = self.source
        if self.score is not None:
            d["score"] = round(float(self.score), 5)
        if self.reviewed:
            d["reviewed"] = True
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Box":
        x1, y1, x2, y2 = d["xyxy"]
        return cls(int(d["cls"]), float(x1), float(y1), float(x2), float(y2),
                   bool(d.get("difficult", False)), bool(d.get("truncated", False)), d.get("source"),
                   None if d.get("score") is None else float(d["score"]), bool(d.get("reviewed", False)))


def _num(v: float):
    """Integers stay integers in JSON (diffs stay readable); others keep full float precision."""
    return int(v) if float(v).is_integer() else float(v)


@dataclass(frozen=True)
class Source:
    """One ingested folder. ``root`` is where its images live; sample paths are relative to it."""

    name: str
    root: str            # absolute path at ingest time (not part of the content hash)
    format: str          # voc | yolo | createml | ultralytics | darknet | synth | manifest
    subset: str | None = None
    annotations_sha256: str | None = None  # hash over the source's annotation files, for provenance
    dvc: dict | None = None  # DVC-tracked folders of the source -> the md5 their .dvc file records (provenance)

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}

    @classmethod
    def from_dict(cls, d: dict) -> "Source":
        return cls(**d)


@dataclass(frozen=True)
class Sample:
    image: str                     # POSIX path relative to its source's root
    sha256: str                    # of the image bytes
    width: int
    height: int
    boxes: tuple[Box, ...] = ()
    source: str = ""               # Source.name
    annotation: str | None = None  # annotation file relative to the source root (None: background image)
    subset: str | None = None      # "custom" | "generalization"
    split: str | None = None       # "train" | "val" | "test"
    group: str | None = None       # samples of one group never straddle a split (video, near-duplicates)
    tags: tuple[str, ...] = field(default_factory=tuple)

    @property
    def key(self) -> str:
        """Unique id of the sample inside a manifest."""
        return f"{self.source}:{self.image}"

    def replace(self, **changes) -> "Sample":
        if "boxes" in changes:
            changes["boxes"] = tuple(changes["boxes"])
        if "tags" in changes:
            changes["tags"] = tuple(sorted(set(changes["tags"])))
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return {
            "image": self.image, "sha256": self.sha256, "width": self.width, "height": self.height,
            "boxes": [b.to_dict() for b in self.boxes], "source": self.source, "annotation": self.annotation,
            "subset": self.subset, "split": self.split, "group": self.group, "tags": list(self.tags),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Sample":
        return cls(
            image=d["image"], sha256=d["sha256"], width=int(d["width"]), height=int(d["height"]),
            boxes=tuple(Box.from_dict(b) for b in d.get("boxes", ())), source=d.get("source", ""),
            annotation=d.get("annotation"), subset=d.get("subset"), split=d.get("split"), group=d.get("group"),
            tags=tuple(d.get("tags", ())),
        )
