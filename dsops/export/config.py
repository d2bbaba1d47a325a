"""Export settings as dataclasses: parsed from the stage params / CLI flags, saved into every export artefact."""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, fields, replace

from dsops.core.errors import UsageError
from dsops.core.types import default_eval_split

CALIB_STRATEGIES = ("random", "stratified")
ORT_CALIBRATION = ("minmax", "percentile", "entropy")
KEEP_FLOAT = ("none", "head")
SILU = ("float", "int8")
RKNN_ALGORITHMS = ("normal", "mmse", "kl_divergence")
RKNN_HYBRID = ("off", "auto")
TARGET_PLATFORM = "rk3588"  # the RK3588S is the same NPU (3 cores, 6 TOPS) and uses the rk3588 target


@dataclass
class CalibConfig:
    count: int = 20                    # the paper calibrated on 20 validation images
    seed: int = 0
    strategy: str = "stratified"       # stratified (covers classes, box sizes, brightness) | random (the paper's)
    split: str = "val"


@dataclass
class OrtConfig:
    enabled: bool = True
    calibration: str = "minmax"        # minmax | percentile | entropy
    keep_float: str = "head"           # head: the last conv of each head branch and what follows stay float
    silu: str = "float"                # float: SiLU between a float conv output and one rounding (as the NPU fuses it)
    percentile: float = 99.999
    opset: int = 19                    # per-channel QDQ needs opset >= 13
    latency_runs: int = 20


@dataclass
class RknnConfig:
    enabled: bool = True
    target_platform: str = TARGET_PLATFORM
    algorithm: str = "normal"          # normal | mmse | kl_divergence
    hybrid: str = "off"                # off | auto (build(auto_hybrid=True) keeps sensitive layers in float16)
    keep_float: str = "head"           # head: the last conv of each head branch runs in float16 (hybrid quantization)
    hybrid_cos_thresh: float = 0.98
    optimization_level: int = 3
    env: str | None = None             # the isolated environment folder (default: rknn_env.default_env())
    python: str | None = None          # or a user-supplied interpreter that has rknn-toolkit2
    timeout_s: int = 1800
    accuracy_analysis: bool = False    # run the toolkit's per-layer accuracy_analysis on one held-out image


@dataclass
class ExportConfig:
    imgsz: int | None = None           # None: the size the model was trained at (640 where its checkpoint says none)
    calib: CalibConfig = field(default_factory=CalibConfig)
    ort: OrtConfig = field(default_factory=OrtConfig)
    rknn: RknnConfig = field(default_factory=RknnConfig)
    eval_split: str | None = None      # None: test, or val where the manifest has no test (train/ + val/ folders)
    eval_limit: int | None = None      # None: every image of eval_split; N: a seeded subset of N (stated in the table)
    cosine_images: int = 8             # held-out images for the per-output cosine check
    min_cosine: float = 0.99
    max_map50_drop: float = 1.0        # points of mAP50 (0-100 scale) INT8 may lose against FP32 (accuracy.GATE_RULE)
    bootstrap_resamples: int = 1000    # paired bootstrap of the test images for the ΔmAP50 interval (0: none)
    ci_level: float = 0.95
    conf: float = 0.001
    iou: float = 0.7
    max_det: int = 300

    def to_dict(self) -> dict:
        return copy.deepcopy(asdict(self))

    @classmethod
    def from_dict(cls, d: dict | None) -> "ExportConfig":
        """Build from a (schema-validated) mapping; unknown keys are a UsageError naming the allowed ones."""
        d = dict(d or {})
        nested = {"calib": CalibConfig, "ort": OrtConfig, "rknn": RknnConfig}
        kwargs = {}
        for key, value in d.items():
            if key in nested:
                kwargs[key] = _sub(nested[key], value, key)
            elif key in {f.name for f in fields(cls)}:
                kwargs[key] = value
            else:
                raise UsageError(f"unknown export setting {key!r}",
                                 fix=f"allowed: {', '.join(f.name for f in fields(cls))}")
        cfg = cls(**kwargs)
        cfg.check()
        return cfg

    def check(self) -> None:
        def bad(msg: str, fix: str):
            raise UsageError(msg, fix=fix)

        if self.imgsz is not None and (self.imgsz % 32 or self.imgsz < 64):
            bad(f"imgsz {self.imgsz} is not a multiple of 32 (>= 64)", "use e.g. 320 or 640 (the largest stride is 32)")
        if self.calib.strategy not in CALIB_STRATEGIES:
            bad(f"calibration strategy {self.calib.strategy!r}", f"use one of {', '.join(CALIB_STRATEGIES)}")
        if self.calib.count < 1:
            bad(f"calibration count {self.calib.count} < 1", "the paper used 20")
        if self.ort.calibration not in ORT_CALIBRATION:
            bad(f"ORT calibration {self.ort.calibration!r}", f"use one of {', '.join(ORT_CALIBRATION)}")
        for section in (self.ort, self.rknn):
            if section.keep_float not in KEEP_FLOAT:
                bad(f"keep_float {section.keep_float!r}", f"use one of {', '.join(KEEP_FLOAT)}")
        if self.ort.silu not in SILU:
            bad(f"ORT silu {self.ort.silu!r}", f"use one of {', '.join(SILU)}")
        if self.ort.opset < 13:
            bad(f"opset {self.ort.opset} < 13", "per-channel QDQ at opset 12 writes a model ONNX Runtime cannot load; "
                                                "use opset >= 13")
        if self.rknn.algorithm not in RKNN_ALGORITHMS:
            bad(f"RKNN algorithm {self.rknn.algorithm!r}", f"use one of {', '.join(RKNN_ALGORITHMS)}")
        if self.rknn.hybrid not in RKNN_HYBRID:
            bad(f"RKNN hybrid {self.rknn.hybrid!r}", f"use one of {', '.join(RKNN_HYBRID)}")
        if self.eval_limit is not None and self.eval_limit < 1:
            bad(f"eval_limit {self.eval_limit} < 1", "leave it unset to evaluate the whole split")


def resolve_for(cfg: ExportConfig, train_config: dict | None, splits: set) -> tuple[ExportConfig, list[str]]:
    """Fill what was left to the run and the data: the input size the model was trained at, and the split to
    evaluate on (test, else val). -> (the config with every field set, lines that say what was chosen)."""
    notes = []
    imgsz = cfg.imgsz
    if imgsz is None:
        trained = (train_config or {}).get("imgsz")
        imgsz = int(trained or 640)
        notes.append(f"imgsz {imgsz}: " + ("the size the model was trained at" if trained else
                                            "the checkpoint records no training size; the paper's"))
    eval_split = cfg.eval_split
    if eval_split is None:
        eval_split = default_eval_split(splits)
        if eval_split == "val":
            notes.append("the manifest has no test split: evaluating on val, without its calibration images "
                         "(a held-out test split gives the fairer figure)")
    return replace(cfg, imgsz=imgsz, eval_split=eval_split), notes


def _sub(cls, value, key: str):
    if not isinstance(value, dict):
        raise UsageError(f"export setting {key!r} must be a mapping, got {type(value).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = set(value) - names
    if unknown:
        raise UsageError(f"unknown {key} setting(s) {sorted(unknown)}", fix=f"allowed: {', '.join(sorted(names))}")
    return cls(**value)
