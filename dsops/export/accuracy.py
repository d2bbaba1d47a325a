"""Comparing backends: per-output cosine similarity against FP32, the accuracy table and the INT8 gate."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np


# An output whose FP32 values all stay below one uint8 step of a [0, 1] score map is "silent": INT8 rounds it to
# zero, which is right, but its cosine is then 0/0-like noise (e.g. a stride-32 score map on images without large
# objects). Such outputs are reported as silent and left out of the cosine check instead of failing it.
SILENT_BELOW = 1.0 / 255
# A level's box output is "unscored" when that level's class scores are silent: no cell of the level scores, so no box
# of it is ever kept, and its regression (untrained where no object of that size was seen) can round any way without
# changing a detection. Its cosine is reported and left out of the check, as a silent output's.


class CosineAccumulator:
    """Cosine similarity of each output against the FP32 reference, over all images seen (one vector per output,
    concatenated across images) plus the worst single image."""

    def __init__(self, names: list[str]):
        self.names = list(names)
        self.dot = np.zeros(len(names))
        self.n_ref = np.zeros(len(names))
        self.n_out = np.zeros(len(names))
        self.worst = np.ones(len(names))
        self.ref_max = np.zeros(len(names))
        self.images = 0

    def add(self, ref: list[np.ndarray], out: list[np.ndarray]) -> None:
        if len(ref) != len(out) or len(ref) != len(self.names):
            raise ValueError(f"expected {len(self.names)} outputs, got {len(ref)} reference and {len(out)} quantized")
        for k, (a, b) in enumerate(zip(ref, out)):
            a = np.asarray(a, np.float64).ravel()
            b = np.asarray(b, np.float64).ravel()
            if a.shape != b.shape:
                raise ValueError(f"output {self.names[k]}: shape {a.shape} vs {b.shape}")
            d, na, nb = float(a @ b), float(a @ a), float(b @ b)
            self.dot[k] += d
            self.n_ref[k] += na
            self.n_out[k] += nb
            self.ref_max[k] = max(self.ref_max[k], float(np.abs(a).max(initial=0.0)))
            if float(np.abs(a).max(initial=0.0)) >= SILENT_BELOW:  # a silent image says nothing about agreement
                self.worst[k] = min(self.worst[k], _cos(d, na, nb))
        self.images += 1

    def result(self) -> dict[str, dict]:
        silent = {name: bool(self.ref_max[k] < SILENT_BELOW) for k, name in enumerate(self.names)}
        return {name: {"cosine": round(_cos(self.dot[k], self.n_ref[k], self.n_out[k]), 6),
                       "worst_image": round(float(self.worst[k]), 6),
                       "fp32_max_abs": round(float(self.ref_max[k]), 6),
                       "silent": silent[name],
                       # the per-level outputs are box_sN, cls_sN, score_sum_sN (dsops/models/export_onnx.py)
                       "unscored": name.startswith("box_") and silent.get("cls_" + name[4:], False)}
                for k, name in enumerate(self.names)}


def checked(v: dict) -> bool:
    """Whether an output's cosine is held to the minimum: it carries signal and a detection can depend on it."""
    return not v["silent"] and not v.get("unscored", False)


def min_cosine(per_output: dict[str, dict]) -> float | None:
    """The worst cosine among the outputs the check covers (None if it covers none)."""
    live = [v["cosine"] for v in per_output.values() if checked(v)]
    return min(live) if live else None


def _cos(d: float, na: float, nb: float) -> float:
    if na == 0 and nb == 0:
        return 1.0  # both all-zero: identical
    return float(d / (np.sqrt(na) * np.sqrt(nb) + 1e-30))


@dataclass
class Row:
    """One line of the export table (mAP in points, 0-100)."""

    backend: str
    file: str | None
    mAP50: float
    mAP50_95: float
    d_mAP50: float | None = None       # vs FP32, points
    d_mAP50_95: float | None = None
    size_mb: float | None = None
    latency_ms: float | None = None    # median, 1 thread, this host (None where not meaningful)
    latency_note: str = ""
    min_cosine: float | None = None    # worst output's cosine vs FP32 over the held-out images
    extra: dict = field(default_factory=dict)
    d_mAP50_ci: list[float] | None = None  # [low, high]: paired bootstrap interval of d_mAP50 over the test images

    def to_dict(self) -> dict:
        return asdict(self)


def rows_with_deltas(fp32: Row, others: list[Row]) -> list[Row]:
    for r in others:
        r.d_mAP50 = round(r.mAP50 - fp32.mAP50, 2)
        r.d_mAP50_95 = round(r.mAP50_95 - fp32.mAP50_95, 2)
    return [fp32, *others]


GATE_RULE = ("an INT8 model fails when it loses more than the limit in mAP50 against FP32 AND the paired bootstrap "
             "interval of that loss excludes zero (the loss is the model's, not the draw of test images'); a loss "
             "over the limit whose interval reaches zero passes with a warning to evaluate on more images")


def gate(rows: list[Row], max_drop: float) -> tuple[list[str], list[str]]:
    """(failures, warnings) of the INT8 rows under GATE_RULE. A row without an interval is judged on its point
    value alone."""
    failures, warnings = [], []
    for r in rows:
        if r.d_mAP50 is None or -r.d_mAP50 <= max_drop:
            continue
        ci = f" (95 % interval {r.d_mAP50_ci[0]:+.2f} .. {r.d_mAP50_ci[1]:+.2f})" if r.d_mAP50_ci else ""
        msg = f"{r.backend} loses {-r.d_mAP50:.2f} mAP50 points against FP32{ci} (limit {max_drop:.2f})"
        if r.d_mAP50_ci is None or r.d_mAP50_ci[1] < 0:
            failures.append(msg)
        else:
            warnings.append(msg + ": not significant on these images; evaluate on more test images to decide")
    return failures, warnings


def format_table(rows: list[Row], images: int, split: str) -> str:
    head = ["backend", "mAP50", "mAP50-95", "dmAP50", "95% interval", "dmAP50-95", "size MB", "latency ms", "min cos"]
    lines = []
    for r in rows:
        lines.append([r.backend, f"{r.mAP50:.2f}", f"{r.mAP50_95:.2f}",
                      "-" if r.d_mAP50 is None else f"{r.d_mAP50:+.2f}", _ci(r),
                      "-" if r.d_mAP50_95 is None else f"{r.d_mAP50_95:+.2f}",
                      "-" if r.size_mb is None else f"{r.size_mb:.2f}",
                      (f"{r.latency_ms:.1f}" if r.latency_ms is not None else "n/a") + (f" {r.latency_note}"
                                                                                        if r.latency_note else ""),
                      "-" if r.min_cosine is None else f"{r.min_cosine:.4f}"])
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))
    out = [f"accuracy on {images} {split} images (mAP in points; interval: paired bootstrap over the images; "
           "latency: median of single-thread runs on this host)",
           fmt(head), fmt(["-" * w for w in widths])]
    out += [fmt(x) for x in lines]
    return "\n".join(out)


def markdown_table(rows: list[Row]) -> str:
    head = ("| backend | mAP50 | mAP50-95 | ΔmAP50 | 95 % interval | ΔmAP50-95 | size MB | latency ms | "
            "min cosine |")
    out = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r.backend} | {r.mAP50:.2f} | {r.mAP50_95:.2f} | "
                   f"{'-' if r.d_mAP50 is None else f'{r.d_mAP50:+.2f}'} | {_ci(r)} | "
                   f"{'-' if r.d_mAP50_95 is None else f'{r.d_mAP50_95:+.2f}'} | "
                   f"{'-' if r.size_mb is None else f'{r.size_mb:.2f}'} | "
                   f"{'n/a' if r.latency_ms is None else f'{r.latency_ms:.1f}'}"
                   f"{(' ' + r.latency_note) if r.latency_note else ''} | "
                   f"{'-' if r.min_cosine is None else f'{r.min_cosine:.4f}'} |")
    return "\n".join(out)


def _ci(r: Row) -> str:
    return "-" if r.d_mAP50_ci is None else f"{r.d_mAP50_ci[0]:+.2f} .. {r.d_mAP50_ci[1]:+.2f}"
