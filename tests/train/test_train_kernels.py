"""benchmarks/train_kernels.py: oneDNN's verbose log of one training step, read into per-kernel time and GFLOP/s."""
from __future__ import annotations

import json

import pytest
import torch

from dsops.models import build_model
from tests.conftest import load_benchmark


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("train_kernels")


def test_problem_descriptors_give_kind_and_direct_convolution_flop(bench):
    assert bench.conv_kind_and_flop("mb16_ic64oc64_ih40oh40kh3sh1dh0ph1_iw40ow40kw3sw1dw0pw1") == (
        "kxk", 2 * 16 * 40 * 40 * 64 * 64 * 9)
    assert bench.conv_kind_and_flop("mb16_ic256oc32_ih40oh40kh1sh1dh0ph0_iw40ow40kw1sw1dw0pw0") == (
        "1x1", 2 * 16 * 40 * 40 * 32 * 256)
    # stride 2: the output grid counts; depthwise: one input channel per output channel
    assert bench.conv_kind_and_flop("mb16_ic3oc16_ih320oh160kh3sh2dh0ph1_iw320ow160kw3sw2dw0pw1")[1] == (
        2 * 16 * 160 * 160 * 16 * 3 * 9)
    assert bench.conv_kind_and_flop("g16mb16_ic16oc16_ih80oh80kh5sh1dh0ph2_iw80ow80kw5sw1dw0pw2") == (
        "depthwise", 2 * 16 * 80 * 80 * 16 * 25)
    lines = ["onednn_verbose,v1,primitive,exec,cpu,convolution,jit:avx2,backward_weights,src:f32 dst:f32,,"
             "alg:convolution_direct,mb16_ic64oc64_ih40oh40kh3sh1dh0ph1_iw40ow40kw3sw1dw0pw1,19.5",
             "onednn_verbose,v1,primitive,exec,cpu,reorder,jit:uni,undef,src:f32 dst:f32,,,16x3x3x3,0.02",
             "onednn_verbose,v1,primitive,create:cache_miss,cpu,convolution,jit:avx2,forward_training,,,,mb1,0.1"]
    rows = bench.summarize(lines)
    assert rows[("kxk", "backward weights")] == {"ms": 19.5, "calls": 1, "gflop": 2 * 16 * 40 * 40 * 64 * 64 * 9 / 1e9}
    assert rows[("reorder", "")]["calls"] == 1 and len(rows) == 2  # creation lines are not executions


def test_a_real_step_is_read_pass_by_pass(bench, tmp_path, capsys):
    out = tmp_path / "k.json"
    assert bench.main(["--model", "yolo11n", "--imgsz", "64", "--batch", "2", "--threads", "1", "--warmup", "1",
                       "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    passes = {(r["kind"], r["pass"]) for r in doc["rows"]}
    assert {("kxk", "forward"), ("kxk", "backward data"), ("kxk", "backward weights")} <= passes
    # every convolution of the network but DFL's (the box decoding, not run in training) runs once; at batch 2 on
    # one thread PyTorch takes its own kernels for some 1x1 ones, which are counted apart
    net = build_model("yolo11n", nc=3)
    convs = [m for name, m in net.named_modules() if isinstance(m, torch.nn.Conv2d) and ".dfl." not in name]
    onednn = sum(r["calls"] for r in doc["rows"] if r["pass"] == "forward")
    assert doc["conv_forwards"] == len(convs) and doc["conv_forwards_outside_onednn"] == len(convs) - onednn >= 0
    assert 0 < doc["conv_ms"] <= doc["onednn_ms"] < doc["step_ms"] and doc["sgemm_gflop_s"] > 0
    assert doc["ceiling_img_s"] == pytest.approx(2 / (doc["conv_ms"] / 1000))
    # the rest by operator: BatchNorm's passes are there, the convolutions (timed from oneDNN's log) are not
    ops = {r["op"]: r for r in doc["other_ops"]}
    assert {"aten::native_batch_norm", "aten::native_batch_norm_backward", "aten::silu"} <= set(ops)
    assert not set(ops) & set(bench.CONV_OPS) and ops["aten::native_batch_norm"]["calls"] == sum(
        isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    assert [r["ms"] for r in doc["other_ops"]] == sorted((r["ms"] for r in doc["other_ops"]), reverse=True)
    out = capsys.readouterr().out
    assert "ceiling with everything but the convolutions free" in out and "| aten::native_batch_norm |" in out
