"""ONNX export: ONNX Runtime reproduces PyTorch for every model and both heads, and the post-processed detections
of both heads equal PyTorch's."""
from __future__ import annotations

import copy

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from dsops.core.errors import UsageError
from dsops.inference import Letterbox, postprocess_decoded, postprocess_rknn
from dsops.models import build_model, export_onnx
from dsops.models.export_onnx import RknnHead, export_model, read_metadata

IMGSZ = 128
MODELS = ("yolo11n", "adg-yolo", "adg-yolo-c3ghost", "adg-yolo-adown", "yolov8n")


def _run(path, x: np.ndarray) -> list[np.ndarray]:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"]).run(None, {"images": x})


def _assert_fp32_close(out: np.ndarray, ref32: np.ndarray, ref64: np.ndarray) -> None:
    """ORT's result equals PyTorch's to 1e-4, or else is within a few times PyTorch's own float32 rounding error of
    the exact (float64) result. Unbounded logits of a deep net carry ~1e-4 of float32 noise, which ORT's kernels
    (approximate sigmoid, other summation order) amplify a few-fold; an export bug shows up as errors of 1e-2 and up."""
    diff = np.abs(out - ref32).max()
    if diff < 1e-4:
        return
    own = np.abs(ref32 - ref64).max()
    assert np.abs(out - ref64).max() <= 5 * own, f"ORT differs by {diff:.2e}; PyTorch fp32 itself by {own:.2e}"


def _image(seed: int = 1) -> np.ndarray:
    return torch.rand(1, 3, IMGSZ, IMGSZ, generator=torch.Generator().manual_seed(seed)).numpy()


@pytest.mark.parametrize("name", MODELS)
def test_ort_equals_pytorch_both_heads(name, realistic_model, tmp_path):
    model = realistic_model(name)
    x = _image()
    with torch.no_grad():
        ref_rknn = [t.numpy() for t in export_model(model, "rknn")(torch.from_numpy(x))]
        ref_dec = model(torch.from_numpy(x)).numpy()  # the unfused eval forward: export must not change the function
        exact = [t.numpy() for t in RknnHead(copy.deepcopy(model).double().fuse())(torch.from_numpy(x).double())]

    out = _run(export_onnx(model, tmp_path / "r.onnx", IMGSZ, head="rknn"), x)
    assert [o.shape for o in out] == [r.shape for r in ref_rknn]
    assert [o.shape[1] for o in out[:3]] == [64, 4, 1] and out[0].shape[2:] == (IMGSZ // 8, IMGSZ // 8)
    for i in range(0, 9, 3):
        # box logits are unbounded (see _assert_fp32_close); scores and their clamped sum live in [0, 1]
        _assert_fp32_close(out[i], ref_rknn[i], exact[i])
        assert np.abs(out[i + 1] - ref_rknn[i + 1]).max() < 1e-4
        assert np.abs(out[i + 2] - ref_rknn[i + 2]).max() < 1e-4
        np.testing.assert_allclose(out[i + 2], np.clip(out[i + 1].sum(1, keepdims=True), 0, 1), atol=1e-6)

    (dec,) = _run(export_onnx(model, tmp_path / "d.onnx", IMGSZ, head="decoded"), x)
    assert dec.shape == (1, 4 + model.nc, sum((IMGSZ // s) ** 2 for s in (8, 16, 32)))
    assert np.abs(dec[:, 4:] - ref_dec[:, 4:]).max() < 1e-4
    assert np.abs(dec[:, :4] - ref_dec[:, :4]).max() / IMGSZ < 1e-4  # boxes as fractions of the input size

    # the scores are spread out (a comparison of constant outputs would prove nothing)
    assert ref_dec[:, 4:].std() > 0.05

    # post-processing: ORT decoded == ORT rknn == PyTorch, box for box
    lb = Letterbox(ratio=0.5, pad_x=0.0, pad_y=16.0, orig_w=256, orig_h=192)
    kw = dict(conf=0.3, iou=0.6)
    want = postprocess_decoded(ref_dec, lb, **kw)
    assert len(want) > 0
    for got in (postprocess_decoded(dec, lb, **kw), postprocess_rknn(out, lb, **kw)):
        assert len(got) == len(want)
        np.testing.assert_array_equal(got.cls, want.cls)
        np.testing.assert_allclose(got.conf, want.conf, atol=1e-4)
        np.testing.assert_allclose(got.xyxy, want.xyxy, atol=0.05)  # px of the 256 x 192 original


def test_export_metadata_opsets_and_errors(tmp_path):
    model = build_model("adg-yolo", nc=2)
    path = export_onnx(model, tmp_path / "m.onnx", (64, 96), head="decoded", opset=13, names=["drone", "bird"])
    proto = onnx.load(str(path))
    assert proto.opset_import[0].version == 13
    assert [d.dim_value for d in proto.graph.input[0].type.tensor_type.shape.dim] == [1, 3, 64, 96]
    meta = read_metadata(path)
    assert meta["names"] == ["drone", "bird"] and meta["head"] == "decoded" and meta["imgsz"] == [64, 96]
    assert meta["model_config"] == model.config.to_dict()
    with pytest.raises(UsageError, match="opset 20"):
        export_onnx(model, tmp_path / "x.onnx", 64, opset=20)
    with pytest.raises(UsageError, match="multiple of the model's largest stride"):
        export_onnx(model, tmp_path / "x.onnx", 100)
    with pytest.raises(UsageError, match="1 class names for a model with nc=2"):
        export_onnx(model, tmp_path / "x.onnx", 64, names=["drone"])
    with pytest.raises(UsageError, match="unknown head"):
        export_onnx(model, tmp_path / "x.onnx", 64, head="raw")
    assert not (tmp_path / "x.onnx").exists()
