"""ONNX Runtime static INT8 on a real (untrained) network: the graph, its settings and its failure modes."""
from pathlib import Path

import numpy as np
import pytest

from dsops.core.errors import DataError
from dsops.core.manifest import Manifest
from dsops.export import ort_int8
from dsops.export.config import OrtConfig
from dsops.export.inputs import prepare
from dsops.inference import OnnxBackend, latency_ms, ort_session


@pytest.fixture(scope="module")
def fp32_and_calib(split_manifest, tmp_path_factory):
    import torch

    from dsops.models import build_model, export_onnx

    torch.manual_seed(0)
    tmp = tmp_path_factory.mktemp("ort")
    fp32 = export_onnx(build_model("adg-yolo", nc=3).eval(), tmp / "m.onnx", imgsz=96, head="rknn")
    m = Manifest.read(split_manifest)
    calib = prepare(m, m.select(split="val")[:4], 96, tmp / "calib")
    return fp32, calib, tmp


def test_qdq_per_channel_uint8_activations(fp32_and_calib):
    import onnx

    fp32, calib, tmp = fp32_and_calib
    int8 = tmp / "int8.onnx"
    settings = ort_int8.quantize(fp32, int8, calib, OrtConfig())
    assert settings["per_channel"] and settings["activations"] == "QUInt8" and settings["opset"] == 19
    g = onnx.load(str(int8)).graph
    ops = [n.op_type for n in g.node]
    assert ops.count("QuantizeLinear") > 10 and ops.count("DequantizeLinear") > ops.count("QuantizeLinear")
    inits = {i.name: i for i in g.initializer}
    # weights: int8 with one scale per output channel; activations: uint8 zero points
    axis_dq = [n for n in g.node if n.op_type == "DequantizeLinear" and n.input[0] in inits
               and inits[n.input[0]].data_type == onnx.TensorProto.INT8 and len(inits[n.input[1]].dims) == 1]
    assert axis_dq, "no per-channel weight DequantizeLinear"
    q_zero = [inits[n.input[2]] for n in g.node if n.op_type == "QuantizeLinear" and len(n.input) > 2]
    assert q_zero and all(z.data_type == onnx.TensorProto.UINT8 for z in q_zero)
    assert int8.stat().st_size < fp32.stat().st_size / 2
    q, f = OnnxBackend(int8), OnnxBackend(fp32)
    assert q.head == f.head == "rknn" and q.imgsz == f.imgsz == (96, 96)
    o, r = q.run(calib[0].load_nhwc()), f.run(calib[0].load_nhwc())
    assert [x.shape for x in o] == [x.shape for x in r] and len(o) == 9
    # the box logits of a real network survive INT8 closely even untrained
    a, b = r[0].ravel(), o[0].ravel()
    assert float(a @ b / np.linalg.norm(a) / np.linalg.norm(b)) > 0.95
    assert latency_ms(OnnxBackend(int8, threads=1), calib[0].load_nhwc()[0], runs=2) > 0


def test_percentile_calibration_on_a_near_constant_tensor_says_use_minmax(fp32_and_calib):
    # untrained, this network has tensors whose float32 range is too narrow for ORT's 2048-bin histogram
    fp32, calib, tmp = fp32_and_calib
    with pytest.raises(DataError, match="percentile calibration failed") as e:
        ort_int8.quantize(fp32, tmp / "p.onnx", calib[:2], OrtConfig(calibration="percentile", percentile=99.9))
    assert "--ort-calibration minmax" in str(e.value)


def test_opset_below_13_is_refused_before_quantizing(fp32_and_calib):
    import onnx

    fp32, calib, tmp = fp32_and_calib
    proto = onnx.load(str(fp32))
    for o in proto.opset_import:
        if o.domain in ("", "ai.onnx"):
            o.version = 12
    old = tmp / "opset12.onnx"
    onnx.save(proto, str(old))
    with pytest.raises(DataError, match="opset 12; per-channel QDQ needs >= 13"):
        ort_int8.quantize(old, tmp / "x.onnx", calib, OrtConfig())


def test_an_unloadable_model_names_the_file(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    with pytest.raises(DataError, match="ONNX Runtime cannot load") as e:
        ort_session(bad)
    assert str(bad) in str(e.value)


def test_the_default_recipe_rounds_each_silu_once_and_leaves_the_head_tail_float(fp32_and_calib):
    """SiLU (Sigmoid, Mul) and every convolution's output stay float, so each activation is rounded once, where
    the next layer reads it; the head's last convolutions and what follows them are not quantized at all."""
    import onnx

    from dsops.export.graph import head_tail, silu_nodes

    fp32, calib, tmp = fp32_and_calib
    model = onnx.load(str(fp32))
    silu = silu_nodes(model)
    sigmoids = [n for n in model.graph.node if n.op_type == "Sigmoid"]
    assert len(silu) == 2 * (len(sigmoids) - 3)  # every Sigmoid is a SiLU's but the three class-score sigmoids
    tail = head_tail(model)
    assert len(tail.convs) == 6 and {o for _, o in tail.ranges} == {o.name for o in model.graph.output}

    def quantized_tensors(path):
        g = onnx.load(str(path)).graph
        return {n.input[0] for n in g.node if n.op_type == "QuantizeLinear"}

    default, every = tmp / "default.onnx", tmp / "every.onnx"
    ort_int8.quantize(fp32, default, calib, OrtConfig())
    ort_int8.quantize(fp32, every, calib, OrtConfig(keep_float="none", silu="int8"))
    producer = {o: n for n in model.graph.node for o in n.output}
    q_default, q_every = quantized_tensors(default), quantized_tensors(every)
    pre_activations = {s.input[0] for s in sigmoids if s.name in silu}  # conv outputs a SiLU reads
    sigmoid_outputs = {s.output[0] for s in sigmoids}
    assert len(pre_activations) > 30
    assert q_every & pre_activations and q_every & sigmoid_outputs       # ORT's own default rounds both
    assert not q_default & (pre_activations | sigmoid_outputs)
    assert not q_default & {o.name for o in model.graph.output}
    # what the next convolution reads, the SiLU's product, is still rounded: the model is INT8 where the NPU is
    silu_outputs = {producer[t].output[0] for t in q_default if t in producer and producer[t].op_type == "Mul"}
    assert len(silu_outputs) > 30


def test_entropy_calibration_clips_ranges_that_minmax_keeps_whole(fp32_and_calib):
    """ORT's quantize_static alone gives entropy 128 bins searched down to 128: one candidate, minmax's range.
    dsops' entropy searches 2048 bins, so some activation ranges come out narrower and none wider."""
    import onnx
    from onnx import numpy_helper

    fp32, calib, tmp = fp32_and_calib

    def activation_scales(path):
        g = onnx.load(str(path)).graph
        inits = {i.name: numpy_helper.to_array(i) for i in g.initializer}
        return {n.input[0]: float(inits[n.input[1]]) for n in g.node
                if n.op_type == "QuantizeLinear" and n.input[0] not in inits}

    minmax, entropy = tmp / "minmax.onnx", tmp / "entropy.onnx"
    ort_int8.quantize(fp32, minmax, calib, OrtConfig())
    settings = ort_int8.quantize(fp32, entropy, calib, OrtConfig(calibration="entropy"))
    assert settings["calibration"] == "entropy" and settings["histogram_bins"] == 2048
    a, b = activation_scales(minmax), activation_scales(entropy)
    assert a.keys() == b.keys() and len(a) > 30
    narrower = [t for t in a if b[t] < a[t] * 0.95]
    assert len(narrower) > len(a) // 10
    assert all(b[t] <= a[t] * (1 + 1e-6) for t in a)
