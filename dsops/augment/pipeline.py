"""An augmentation pipeline: a validated YAML list of albumentations transforms, made bbox-aware.

The YAML (schema ``augment-pipeline``) names transforms and their keyword arguments; ``build_compose`` turns it
into ``albumentations.Compose`` with ``BboxParams(format="pascal_voc", clip=True)`` so boxes follow every spatial
transform and boxes a hair outside the image are clipped instead of rejected. The run folder keeps both the YAML
and albumentations' own serialized form (stamped with its version).
"""
from __future__ import annotations

import copy
import difflib
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from dsops.core.errors import UsageError
from dsops.core.schema import load_config, validate

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")  # albumentations checks PyPI for updates on import otherwise

DEFAULT_PIPELINE = Path(__file__).resolve().parents[2] / "pipelines" / "augment" / "default.yaml"


@dataclass
class AugmentPipeline:
    transforms: list[dict] = field(default_factory=list)
    min_visibility: float = 0.1
    min_size: float = 2.0
    source: str | None = None  # the file it was read from, for messages

    def to_dict(self) -> dict:
        return {"version": 1, "min_visibility": self.min_visibility, "min_size": self.min_size,
                "transforms": copy.deepcopy(self.transforms)}

    @classmethod
    def from_dict(cls, d: dict, source: str | None = None) -> "AugmentPipeline":
        validate(d, "augment-pipeline", file=source)
        return cls(copy.deepcopy(d["transforms"]), float(d.get("min_visibility", 0.1)),
                   float(d.get("min_size", 2.0)), source)


def load_pipeline(path: str | os.PathLike | None) -> AugmentPipeline:
    """Read and validate a pipeline YAML; ``None`` means the default pipeline."""
    path = Path(path) if path is not None else DEFAULT_PIPELINE
    return AugmentPipeline.from_dict(load_config(path, "augment-pipeline"), source=str(path))


def build_compose(pipeline: AugmentPipeline, seed: int | None = None):
    """The albumentations Compose for ``pipeline``; labels travel in the ``cls`` field. An empty pipeline gives None
    (the dataset then applies nothing) without importing albumentations, so a machine without it can still train
    with ``transforms: []``: mosaic, letterbox and box clipping are dsops' own."""
    if not pipeline.transforms:
        return None
    import albumentations as A

    transforms = []
    for i, t in enumerate(pipeline.transforms):
        name = t["name"]
        cls = getattr(A, name, None)
        if not (isinstance(cls, type) and issubclass(cls, A.BasicTransform)):
            known = [n for n in dir(A) if isinstance(getattr(A, n), type) and issubclass(getattr(A, n), A.BasicTransform)]
            near = difflib.get_close_matches(name, known, n=1)
            raise UsageError(f"transforms.{i}.name: {name!r} is not an albumentations {A.__version__} transform",
                             file=pipeline.source,
                             fix=(f"did you mean {near[0]!r}? " if near else "") + "see albumentations' transform list")
        kwargs = dict(t.get("params") or {})
        if "p" in t:
            kwargs["p"] = t["p"]
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                transforms.append(cls(**kwargs))
        except (TypeError, ValueError) as e:
            raise UsageError(f"transforms.{i} ({name}): {e}", file=pipeline.source,
                             fix=f"check the arguments of albumentations.{name}") from None
        for w in caught:  # albumentations only warns about unknown arguments, then ignores them
            if "not valid for transform" in str(w.message):
                raise UsageError(f"transforms.{i} ({name}): {w.message}", file=pipeline.source,
                                 fix=f"check the argument names of albumentations.{name}")
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    bbox = A.BboxParams(format="pascal_voc", label_fields=["cls"], clip=True, min_visibility=pipeline.min_visibility,
                        min_width=pipeline.min_size, min_height=pipeline.min_size)
    try:
        return A.Compose(transforms, bbox_params=bbox, seed=seed)
    except (TypeError, ValueError, NotImplementedError) as e:
        raise UsageError(f"cannot build the pipeline: {e}", file=pipeline.source,
                         fix="every transform must support bounding boxes") from None


def serialize(compose) -> dict:
    """albumentations' own serialized form, stamped with its version (reloadable with A.from_dict); for an empty
    pipeline (no Compose) a record that says so."""
    if compose is None:
        return {"__version__": None, "transform": None, "note": "empty pipeline: albumentations not used"}
    import albumentations as A

    return A.to_dict(compose)
