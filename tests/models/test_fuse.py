"""BN folding: fused and unfused networks compute the same function."""
from __future__ import annotations

import copy

import pytest
import torch


IMGSZ = 128
MODELS = ("yolo11n", "adg-yolo", "adg-yolo-c3ghost", "adg-yolo-adown", "yolov8n")


@pytest.mark.parametrize("name", MODELS)
def test_fused_equals_unfused(name, realistic_model):
    model = realistic_model(name)
    x = torch.rand(1, 3, IMGSZ, IMGSZ, generator=torch.Generator().manual_seed(1))
    # float64: the folding is exact algebra, so any difference beyond rounding is a bug
    m64 = copy.deepcopy(model).double()
    f64 = copy.deepcopy(m64).fuse()
    with torch.no_grad():
        ref, out = m64(x.double()), f64(x.double())
    assert f64.is_fused and not m64.is_fused
    assert float((ref - out).abs().max()) < 1e-4
    # float32, as deployed: scores and boxes (as fractions of the input size) agree to 1e-4. Boxes in pixels can
    # differ by ~1e-3 px here, which is fp32 rounding of the unfused net itself (it differs as much from float64).
    f32 = copy.deepcopy(model).fuse()
    with torch.no_grad():
        ref32, out32 = model(x), f32(x)
    assert float((ref32[:, 4:] - out32[:, 4:]).abs().max()) < 1e-4
    assert float((ref32[:, :4] - out32[:, :4]).abs().max()) / IMGSZ < 1e-4
    # the weights moved: a fuse that did nothing would have passed the checks above only with identity BN
    assert not torch.equal(f32.model[0].conv.weight, model.model[0].conv.weight)
