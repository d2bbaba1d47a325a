"""Model names -> configs -> networks. Names are cfg file stems, optionally with a scale letter: ``yolo11s``,
``yolov8m``, ``adg-yolo`` (its default scale n), ``adg-yolo-s`` or ``adg-yolo`` with ``scale="s"``."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from dsops.core.errors import UsageError

CFG_DIR = Path(__file__).resolve().parent / "cfg"


def available_families() -> list[str]:
    return sorted(p.stem for p in CFG_DIR.glob("*.yaml"))


@lru_cache(maxsize=None)
def _load_family(family: str) -> dict:
    from dsops.core.schema import load_config

    return load_config(CFG_DIR / f"{family}.yaml", "model-config")


def available_models() -> list[str]:
    """The canonical names at each family's default scale (what `dsops model info` lists)."""
    return [canonical_name(f, _load_family(f)["default_scale"]) for f in available_families()]


def canonical_name(family: str, scale: str) -> str:
    """yolo11 + n -> yolo11n; adg-yolo + n (its default) -> adg-yolo; adg-yolo + s -> adg-yolo-s."""
    if family[-1].isdigit():
        return family + scale
    return family if scale == _load_family(family)["default_scale"] else f"{family}-{scale}"


def resolve(name: str, scale: str | None = None) -> tuple[str, str]:
    """Model name (+ optional scale) -> (family, scale)."""
    families = available_families()
    key = name.strip().lower().removesuffix(".yaml")
    family = None
    if key in families:
        family, implied = key, None
    elif key[:-1] in families:                               # yolo11s
        family, implied = key[:-1], key[-1]
    elif key.rsplit("-", 1)[0] in families and len(key.rsplit("-", 1)[-1]) == 1:  # adg-yolo-s
        family, implied = key.rsplit("-", 1)
    if family is None:
        import difflib

        near = difflib.get_close_matches(key, families + available_models(), n=1)
        raise UsageError(f"unknown model {name!r}",
                         fix=(f"did you mean {near[0]!r}? " if near else "") + f"known: {', '.join(available_models())}")
    scales = _load_family(family)["scales"]
    if implied and scale and implied != scale:
        raise UsageError(f"model {name!r} names scale {implied!r} but scale={scale!r} was also given",
                         fix="give the scale once")
    chosen = scale or implied or _load_family(family)["default_scale"]
    if chosen not in scales:
        raise UsageError(f"model family {family!r} has no scale {chosen!r}", fix=f"scales: {', '.join(scales)}")
    return family, chosen


def model_config(name: str, nc: int, scale: str | None = None):
    from dsops.models.model import ModelConfig

    if not isinstance(nc, int) or nc < 1:
        raise UsageError(f"nc must be a positive integer, got {nc!r}")
    family, scale = resolve(name, scale)
    cfg = _load_family(family)
    depth, width, max_ch = cfg["scales"][scale]
    return ModelConfig(name=canonical_name(family, scale), family=family, nc=nc, scale=scale, depth=float(depth),
                       width=float(width), max_channels=int(max_ch), head_style=cfg["head_style"],
                       backbone=[list(r) for r in cfg["backbone"]], head=[list(r) for r in cfg["head"]])


def build_model(name: str, nc: int, scale: str | None = None):
    """Build a freshly initialised DetectionModel (train mode), e.g. ``build_model("adg-yolo", nc=4)``."""
    from dsops.models.model import DetectionModel

    return DetectionModel(model_config(name, nc, scale))


def build_model_from_config(config):
    """Rebuild a network from ``ModelConfig.to_dict()`` (as saved in checkpoints) or a ModelConfig."""
    from dsops.models.model import DetectionModel, ModelConfig

    return DetectionModel(config if isinstance(config, ModelConfig) else ModelConfig.from_dict(config))


def reference_yaml(name: str, nc: int, scale: str | None = None) -> dict:
    """The network as a model YAML the reference implementation (Ultralytics) builds: its own keys only (nc, one
    scale, backbone, head), so ``YOLO(path)`` trains the same layers dsops does (same parameter count: the parity
    table in tests/models). dsops' extra keys are dropped; the v8-style head follows there from the absence of
    C3k2, as here from ``head_style``."""
    family, scale = resolve(name, scale)
    cfg = _load_family(family)
    return {"nc": int(nc), "scale": scale, "scales": {scale: list(cfg["scales"][scale])},
            "backbone": [list(r) for r in cfg["backbone"]], "head": [list(r) for r in cfg["head"]]}
