import numpy as np
import pytest

from dsops.export.accuracy import CosineAccumulator, Row, format_table, gate, min_cosine, rows_with_deltas
from dsops.export.config import ExportConfig
from dsops.core.errors import UsageError


def test_cosine_is_per_output_over_all_images_and_keeps_the_worst_image():
    rng = np.random.default_rng(0)
    acc = CosineAccumulator(["a", "b"])
    ref1, ref2 = [rng.normal(size=(1, 4, 3, 3)), rng.normal(size=(1, 1, 3, 3))], \
        [rng.normal(size=(1, 4, 3, 3)), rng.normal(size=(1, 1, 3, 3))]
    acc.add(ref1, [ref1[0] * 2.0, -ref1[1]])          # scaled copy: cosine 1; negated: -1
    acc.add(ref2, [ref2[0] * 2.0, ref2[1]])
    res = acc.result()
    assert res["a"]["cosine"] == pytest.approx(1.0) and res["a"]["worst_image"] == pytest.approx(1.0)
    assert res["b"]["worst_image"] == pytest.approx(-1.0)
    a, b = np.concatenate([ref1[1].ravel(), ref2[1].ravel()]), np.concatenate([-ref1[1].ravel(), ref2[1].ravel()])
    assert res["b"]["cosine"] == pytest.approx(float(a @ b / np.linalg.norm(a) / np.linalg.norm(b)), abs=1e-6)
    with pytest.raises(ValueError, match="shape"):
        acc.add(ref1, [ref1[0][:, :2], ref1[1]])


def test_an_output_below_one_uint8_step_is_silent_not_a_failure():
    acc = CosineAccumulator(["live", "quiet"])
    live = np.linspace(0, 0.9, 50).reshape(1, 1, 5, 10)
    quiet = np.full((1, 1, 5, 10), 1e-4)
    acc.add([live, quiet], [live.round(2), np.zeros_like(quiet)])
    res = acc.result()
    assert not res["live"]["silent"] and res["live"]["cosine"] > 0.999
    assert res["quiet"]["silent"] and res["quiet"]["cosine"] == 0.0
    assert min_cosine(res) == res["live"]["cosine"]


def test_the_box_output_of_a_level_whose_scores_are_silent_is_unscored_and_left_out_of_the_check():
    # an untrained stride-32 level (no object that large in training): its scores stay silent, its box regression
    # is noise that INT8 rounds anyhow (cosine ~0.5 here), yet no detection comes from it
    rng = np.random.default_rng(0)
    names = ["box_s8", "cls_s8", "score_sum_s8", "box_s32", "cls_s32", "score_sum_s32"]
    box8, box32 = rng.normal(size=(1, 64, 4, 4)), rng.normal(size=(1, 64, 2, 2))
    cls8, cls32 = rng.uniform(0, 0.9, (1, 3, 4, 4)), np.full((1, 3, 2, 2), 2e-4)
    ref = [box8, cls8, cls8.sum(1, keepdims=True), box32, cls32, cls32.sum(1, keepdims=True)]
    out = [box8 + rng.normal(0, 0.02, box8.shape), cls8, ref[2], box32 + rng.normal(0, 1.0, box32.shape),
           np.zeros_like(cls32), np.zeros_like(ref[5])]
    acc = CosineAccumulator(names)
    acc.add(ref, out)
    res = acc.result()
    assert [n for n in names if res[n]["unscored"]] == ["box_s32"]
    assert not res["box_s32"]["silent"] and res["box_s32"]["cosine"] < 0.9     # reported as it is
    assert res["cls_s32"]["silent"] and not res["box_s8"]["unscored"]
    assert min_cosine(res) == min(res[n]["cosine"] for n in ("box_s8", "cls_s8", "score_sum_s8"))
    assert min_cosine(res) > 0.99


def test_gate_fails_only_beyond_the_threshold():
    fp32 = Row("fp32", None, 80.0, 50.0)
    rows = rows_with_deltas(fp32, [Row("ort", None, 79.2, 49.0), Row("rknn", None, 78.5, 48.0)])
    assert [r.d_mAP50 for r in rows] == [None, -0.8, -1.5]
    assert gate(rows, 1.0) == (["rknn loses 1.50 mAP50 points against FP32 (limit 1.00)"], [])
    assert gate(rows, 2.0) == ([], [])
    table = format_table(rows, 10, "test")
    assert "rknn" in table and "-1.50" in table and "10 test images" in table


def test_gate_fails_a_loss_over_the_limit_only_when_its_interval_excludes_zero():
    fp32 = Row("fp32", None, 80.0, 50.0)
    real = Row("real", None, 78.5, 48.0, d_mAP50_ci=[-2.4, -0.6])
    noise = Row("noise", None, 78.5, 48.0, d_mAP50_ci=[-3.1, 0.2])
    small = Row("small", None, 79.5, 49.0, d_mAP50_ci=[-0.9, -0.1])  # significant, but within the limit
    failures, warnings = gate(rows_with_deltas(fp32, [real, noise, small]), 1.0)
    assert failures == ["real loses 1.50 mAP50 points against FP32 (95 % interval -2.40 .. -0.60) (limit 1.00)"]
    assert len(warnings) == 1 and warnings[0].startswith("noise loses 1.50") and "more test images" in warnings[0]
    assert "-3.10 .. +0.20" in format_table([fp32, real, noise, small], 10, "test")


@pytest.mark.parametrize("bad, match", [({"imgsz": 100}, "multiple of 32"), ({"ort": {"opset": 12}}, "opset 12"),
                                        ({"calib": {"strategy": "kmeans"}}, "strategy"),
                                        ({"rknn": {"algoritm": "mmse"}}, "unknown rknn setting"),
                                        ({"calibration": {}}, "unknown export setting")])
def test_config_errors_name_the_setting(bad, match):
    with pytest.raises(UsageError, match=match):
        ExportConfig.from_dict(bad)


def test_config_round_trips_and_matches_its_schema():
    from dsops.core.schema import validate

    cfg = ExportConfig.from_dict({"imgsz": 320, "calib": {"count": 10, "strategy": "stratified"},
                                  "rknn": {"algorithm": "mmse"}})
    d = cfg.to_dict()
    validate(d, "stage-export")
    assert ExportConfig.from_dict(d) == cfg and d["calib"]["seed"] == 0 and d["max_map50_drop"] == 1.0
