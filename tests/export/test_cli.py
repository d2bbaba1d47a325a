"""`dsops export int8` flags and exit status (the export itself is covered end to end in test_export_int8.py)."""
import pytest

from dsops.cli import main
from dsops.export import int8


@pytest.fixture
def fake_export(monkeypatch, tmp_path):
    """Replace the export with one that records its config and reports the given gate failures."""
    seen = {}

    def install(failures):
        def fake(run, manifest, out, cfg, log=print):
            seen["cfg"] = cfg
            return int8.ExportReport({"warnings": []}, "TABLE", failures, out)

        monkeypatch.setattr(int8, "export_int8", fake)
        return seen

    return install


def test_flags_override_the_config_file(fake_export, tmp_path):
    seen = fake_export([])
    cfg = tmp_path / "export.yaml"
    cfg.write_text("imgsz: 320\ncalib: {count: 10, seed: 3}\nrknn: {algorithm: mmse}\n")
    rc = main(["export", "int8", str(tmp_path), "--manifest", "m.jsonl", "-o", str(tmp_path / "out"),
               "--config", str(cfg), "--calib-seed", "5", "--calib-strategy", "stratified", "--no-ort",
               "--rknn-analysis", "--max-map50-drop", "0.5"])
    assert rc == 0
    c = seen["cfg"]
    assert (c.imgsz, c.calib.count, c.calib.seed, c.calib.strategy) == (320, 10, 5, "stratified")
    assert c.rknn.algorithm == "mmse" and c.rknn.accuracy_analysis and not c.ort.enabled
    assert c.max_map50_drop == 0.5


def test_a_failed_gate_exits_1_and_names_the_per_layer_analysis(fake_export, tmp_path, capsys):
    fake_export(["RKNN INT8 loses 2.00 mAP50 points against FP32 (limit 1.00)"])
    rc = main(["export", "int8", str(tmp_path), "--manifest", "m.jsonl", "-o", str(tmp_path / "out")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "accuracy gate failed" in err and "loses 2.00 mAP50" in err
    assert "--rknn-analysis" in err and "accuracy_analysis" in err


def test_a_bad_config_key_is_a_usage_error(tmp_path, capsys):
    cfg = tmp_path / "export.yaml"
    cfg.write_text("calib: {cout: 10}\n")
    rc = main(["export", "int8", str(tmp_path), "--manifest", "m.jsonl", "-o", str(tmp_path / "o"),
               "--config", str(cfg)])
    assert rc == 2 and "did you mean 'count'" in capsys.readouterr().err
