"""Parameter and FLOP parity with the reference implementation, name resolution and the build contract."""
from __future__ import annotations

import pytest
import torch

from dsops.core.errors import UsageError
from dsops.models import available_models, build_model, build_model_from_config, resolve
from dsops.models.blocks import C3k2
from dsops.models.flops import gflops, n_params, summary

# nc = 4, 640 x 640, measured on the reference implementation (the table).
TABLE = {
    "yolo11n": (2_590_620, 2_582_932, 6.32),
    "adg-yolo": (1_885_276, 1_878_860, 5.75),
    "adg-yolo-c3ghost": (2_364_508, 2_358_092, 6.77),
    "adg-yolo-adown": (2_111_388, 2_103_700, 5.29),
    "yolov8n": (3_011_628, 3_006_428, 8.09),
}

# nc = 80 parameter counts printed by the reference's model summaries: checks every scale rule (depth, width,
# max channels, C3k inner blocks at m/l/x).
REFERENCE_NC80 = {
    "yolo11n": 2_624_080, "yolo11s": 9_458_752, "yolo11m": 20_114_688, "yolo11l": 25_372_160,
    "yolo11x": 56_966_176, "yolov8n": 3_157_200, "yolov8s": 11_166_560, "yolov8m": 25_902_640,
}


@pytest.mark.parametrize("name", list(TABLE))
def test_params_and_gflops_match_the_reference(name):
    params, params_fused, ref_gflops = TABLE[name]
    model = build_model(name, nc=4)
    assert n_params(model) == params
    assert abs(gflops(model, 640) - ref_gflops) <= 0.01  # the issue allows 0.10; the table is rounded to 0.01
    model.fuse()
    assert model.is_fused
    assert n_params(model) == params_fused


@pytest.mark.parametrize("name", list(REFERENCE_NC80))
def test_scales_match_reference_param_counts(name):
    with torch.device("meta"):  # shapes only: no weight initialisation
        model = build_model(name, nc=80)
    assert n_params(model) == REFERENCE_NC80[name]


def test_attention_matmuls_are_counted_only_on_request():
    model = build_model("yolo11n", nc=4)
    # C2PSA at P5 (20 x 20 = 400 positions, 2 heads of key 32 + value 64): 2 x 2 x 400^2 x 96 FLOPs
    assert gflops(model, 640, attention=True) - gflops(model, 640) == pytest.approx(2 * 2 * 400 ** 2 * 96 / 1e9)


def test_model_list_and_names():
    assert set(TABLE) <= set(available_models())
    assert resolve("yolo11s") == ("yolo11", "s")
    assert resolve("adg-yolo") == ("adg-yolo", "n")
    assert resolve("adg-yolo-s") == ("adg-yolo", "s")
    assert resolve("adg-yolo", "m") == ("adg-yolo", "m")
    assert resolve("adg-yolo-c3ghost") == ("adg-yolo-c3ghost", "n")
    with pytest.raises(UsageError, match="did you mean 'adg-yolo'"):
        resolve("adg-yol")
    with pytest.raises(UsageError, match="scales"):
        resolve("yolo11q")


@pytest.mark.parametrize("name", list(TABLE))
def test_head_style_follows_the_reference_rule(name):
    """The reference builds the YOLO11 (depth-wise) class branch only when a C3k2 is in the network."""
    model = build_model(name, nc=4)
    has_c3k2 = any(isinstance(m, C3k2) for m in model.modules())
    assert model.config.head_style == ("v11" if has_c3k2 else "v8")


def test_adg_yolo_replaces_the_layers_the_paper_names():
    rows = {i: r[2] for i, r in enumerate(build_model("adg-yolo", 4).config.backbone
                                           + build_model("adg-yolo", 4).config.head)}
    assert [i for i, m in rows.items() if m == "C3Ghost"] == [2, 4, 6, 8, 13, 16, 19, 22]
    assert [i for i, m in rows.items() if m == "ADown"] == [3, 5, 7, 17, 20]
    assert (rows[0], rows[1], rows[9], rows[10]) == ("Conv", "Conv", "SPPF", "C2PSA")


def test_contract_shapes_and_config_round_trip():
    model = build_model("adg-yolo", nc=3)
    assert model.stride.tolist() == [8.0, 16.0, 32.0] and model.nc == 3 and model.reg_max == 16
    x = torch.rand(2, 3, 64, 96)
    model.train()
    raw = model(x)
    assert [tuple(t.shape) for t in raw] == [(2, 67, 8, 12), (2, 67, 4, 6), (2, 67, 2, 3)]
    model.eval()
    with torch.no_grad():
        out = model(x)
    assert out.shape == (2, 7, 8 * 12 + 4 * 6 + 2 * 3)
    assert float(out[:, 4:].min()) >= 0 and float(out[:, 4:].max()) <= 1
    # first anchor: cell (0, 0) of stride 8, centred at (4, 4)
    rebuilt = build_model_from_config(model.config.to_dict())
    rebuilt.load_state_dict(model.state_dict())
    with torch.no_grad():
        assert torch.equal(rebuilt.eval()(x), out)


def test_summary_table_adds_up():
    s = summary(build_model("yolo11n", nc=4), 640)
    assert s["params"] == TABLE["yolo11n"][0] and s["params_fused"] == TABLE["yolo11n"][1]
    assert s["layers"] == 24 and len(s["table"]) == 24
    assert sum(r["params"] for r in s["table"]) == s["params"]
    assert sum(r["macs"] for r in s["table"]) * 2 / 1e9 == pytest.approx(s["gflops"], abs=1e-4)
    assert s["table"][10]["module"] == "C2PSA" and s["table"][10]["out_shape"] == (1, 256, 20, 20)
