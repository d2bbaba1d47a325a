"""Portable INT8 with ONNX Runtime: static QDQ quantization (per-channel QInt8 weights, QUInt8 activations)
calibrated on the same images as the RKNN model, plus FP32/INT8 latency at one thread.

QUInt8 activations: on this CPU QInt8 activations ran 2-3x slower than FP32, QUInt8 ran faster. Opset >= 13:
per-channel QDQ needs the ``axis`` attribute of QuantizeLinear/DequantizeLinear, which opset 12 lacks (the model
written at opset 12 fails to load).
"""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from dsops.core.errors import DataError
from dsops.export.config import OrtConfig
from dsops.export.graph import head_tail, silu_nodes
from dsops.export.inputs import PreparedImage


def session(path: Path, threads: int | None = None):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    if threads:
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # ORT raises several types for bad graphs; say which file, keep the cause
        raise DataError(f"ONNX Runtime cannot load the model: {e}", file=str(path),
                        fix="re-export it with `dsops export onnx`") from e


class _Reader:
    """Feeds prepared uint8 arrays (the same files the RKNN toolkit calibrates on) to ORT, one per get_next()."""

    def __init__(self, input_name: str, images: list[PreparedImage]):
        self.input_name, self.images, self.i = input_name, images, 0

    def get_next(self):
        if self.i >= len(self.images):
            return None
        self.i += 1
        return {self.input_name: self.images[self.i - 1].load_float()}

    def rewind(self):
        self.i = 0


def calibration_reader(input_name: str, images: list[PreparedImage]):
    """An onnxruntime CalibrationDataReader over ``images`` (onnxruntime is imported only when one is made)."""
    from onnxruntime.quantization import CalibrationDataReader

    return type("CalibReader", (_Reader, CalibrationDataReader), {})(input_name, images)


def quantize(fp32: Path, out: Path, calib: list[PreparedImage], cfg: OrtConfig) -> dict:
    """FP32 ONNX -> INT8 QDQ ONNX at ``out``; returns the settings used (recorded in the export manifest)."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    opset = max((o.version for o in onnx.load(str(fp32), load_external_data=False).opset_import
                 if o.domain in ("", "ai.onnx")), default=0)
    if opset < 13:
        raise DataError(f"the FP32 model has opset {opset}; per-channel QDQ needs >= 13", file=str(fp32),
                        fix="re-export with `dsops export onnx --opset 19`")
    method_extra = {"CalibPercentile": cfg.percentile} if cfg.calibration == "percentile" else {}
    input_name = session(fp32).get_inputs()[0].name
    method = {"minmax": CalibrationMethod.MinMax, "percentile": CalibrationMethod.Percentile,
              "entropy": CalibrationMethod.Entropy}[cfg.calibration]
    with tempfile.TemporaryDirectory(prefix="dsops-ort-") as tmp:
        prep = Path(tmp) / "pre.onnx"
        # shape inference + constant folding first, as ORT recommends: more nodes get quantized, fewer Q/DQ pairs
        quant_pre_process(str(fp32), str(prep), skip_symbolic_shape=True)
        graph = onnx.load(str(prep))
        kept = head_tail(graph).nodes if cfg.keep_float == "head" else []
        extra = dict(method_extra)
        if cfg.silu == "float":
            silu = silu_nodes(graph)
            kept += [n for n in silu if n not in kept]
            # the convolution's output stays float too: it is the SiLU's input, rounded only after the SiLU
            extra["OpTypesToExcludeOutputQuantization"] = ["Conv"]
        try:
            quantize_static(str(prep), str(out), calibration_reader(input_name, calib), quant_format=QuantFormat.QDQ,
                            per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            calibrate_method=method, extra_options=extra, nodes_to_exclude=kept,
                            calibration_providers=["CPUExecutionProvider"])
        except ValueError as e:
            if "Too many bins" not in str(e):
                raise
            # ORT's histogram collector cannot bin a tensor whose float32 range is too narrow for its 2048 bins
            raise DataError(f"ONNX Runtime percentile calibration failed: {e} (a tensor of the model is almost "
                            "constant over the calibration images)", file=str(fp32),
                            fix="use --ort-calibration minmax, or more / more varied calibration images") from e
    return {"format": "QDQ", "per_channel": True, "weights": "QInt8", "activations": "QUInt8",
            "calibration": cfg.calibration, **({"percentile": cfg.percentile} if method_extra else {}),
            "keep_float": cfg.keep_float, "silu": cfg.silu, "float_nodes": len(kept),
            "calibration_images": len(calib), "opset": opset}



def run_outputs(path: Path, images: list[PreparedImage], threads: int | None = None):
    """Yield (image, list of output arrays) for each prepared image."""
    sess = session(path, threads)
    name = sess.get_inputs()[0].name
    for im in images:
        yield im, sess.run(None, {name: im.load_float()})


def latency_ms(path: Path, image: PreparedImage, runs: int, threads: int = 1) -> float:
    """Median wall time of one inference (after two warm-up runs), single-threaded unless told otherwise."""
    sess = session(path, threads)
    feed = {sess.get_inputs()[0].name: image.load_float()}
    for _ in range(2):
        sess.run(None, feed)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, feed)
        times.append((time.perf_counter() - t) * 1000)
    return float(statistics.median(times))


def output_names(path: Path) -> list[str]:
    return [o.name for o in session(path).get_outputs()]


def as_float32(outputs) -> list[np.ndarray]:
    return [np.asarray(o, dtype=np.float32) for o in outputs]
