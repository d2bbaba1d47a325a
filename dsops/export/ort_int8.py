"""Portable INT8 with ONNX Runtime: static QDQ quantization (per-channel QInt8 weights, QUInt8 activations)
calibrated on the same images as the RKNN model. The quantized model runs on dsops.inference.OnnxBackend.

QUInt8 activations: on this CPU QInt8 activations ran 2-3x slower than FP32, QUInt8 ran faster. Opset >= 13:
per-channel QDQ needs the ``axis`` attribute of QuantizeLinear/DequantizeLinear, which opset 12 lacks (the model
written at opset 12 fails to load).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from dsops.core.errors import DataError
from dsops.core.progress import progress_bar
from dsops.export.config import OrtConfig
from dsops.export.entropy import kl_threshold
from dsops.export.graph import head_tail, silu_nodes
from dsops.export.inputs import PreparedImage
from dsops.inference import ort_session

ENTROPY_BINS, ENTROPY_QUANTIZED_BINS = 2048, 128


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


def entropy_ranges(model: Path, calib: list[PreparedImage], input_name: str, tmp: Path) -> Path:
    """KL-divergence (entropy) ranges of every tensor of ``model``, as an ORT calibration cache in ``tmp``.

    quantize_static builds its entropy calibrator with 128 histogram bins and 128 quantized bins and passes neither
    option on, which leaves the KL search a single candidate, the full range: minmax under another name (every
    scale of the quickstart's model came out equal). So ORT's collector histograms each tensor into 2048 bins here,
    dsops.export.entropy searches them down to 128 (ORT's own search would take minutes), and the ranges reach
    quantize_static through its calibration cache (onnxruntime >= 1.27).
    """
    from onnxruntime.quantization import (CalibrationMethod, TensorData, TensorsData, create_calibrator,
                                          save_tensors_data)

    calibrator = create_calibrator(model, augmented_model_path=str(tmp / "entropy-augmented.onnx"),
                                   calibrate_method=CalibrationMethod.Entropy, providers=["CPUExecutionProvider"],
                                   extra_options={"num_bins": ENTROPY_BINS,
                                                  "num_quantized_bins": ENTROPY_QUANTIZED_BINS})
    calibrator.collect_data(calibration_reader(input_name, calib))
    ranges = {}
    histograms = calibrator.collector.histogram_dict
    for name, (hist, edges, lowest, highest, _) in progress_bar(histograms.items(), total=len(histograms),
                                                                desc="entropy ranges", unit="tensor"):
        low, high = kl_threshold(hist, edges, lowest, highest, ENTROPY_QUANTIZED_BINS)
        ranges[name] = TensorData(lowest=low, highest=high)
    cache = tmp / "entropy-ranges.json"
    save_tensors_data(TensorsData(CalibrationMethod.Entropy, ranges), cache)
    return cache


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
    input_name = ort_session(fp32).get_inputs()[0].name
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
            ranges = entropy_ranges(prep, calib, input_name, Path(tmp)) if cfg.calibration == "entropy" else None
            quantize_static(str(prep), str(out), calibration_reader(input_name, calib), quant_format=QuantFormat.QDQ,
                            per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            calibrate_method=method, extra_options=extra, nodes_to_exclude=kept,
                            calibration_providers=["CPUExecutionProvider"], calibration_cache_path=ranges)
        except ValueError as e:
            if "Too many bins" not in str(e):
                raise
            # ORT's histogram collector cannot bin a tensor whose float32 range is too narrow for its 2048 bins
            raise DataError(f"ONNX Runtime {cfg.calibration} calibration failed: {e} (a tensor of the model is almost "
                            "constant over the calibration images)", file=str(fp32),
                            fix="use --ort-calibration minmax, or more / more varied calibration images") from e
    return {"format": "QDQ", "per_channel": True, "weights": "QInt8", "activations": "QUInt8",
            "calibration": cfg.calibration, **({"percentile": cfg.percentile} if method_extra else {}),
            **({"histogram_bins": ENTROPY_BINS, "quantized_bins": ENTROPY_QUANTIZED_BINS}
               if cfg.calibration == "entropy" else {}),
            "keep_float": cfg.keep_float, "silu": cfg.silu, "float_nodes": len(kept),
            "calibration_images": len(calib), "opset": opset}
