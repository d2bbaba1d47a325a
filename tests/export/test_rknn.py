"""The RKNN worker in the isolated toolkit environment: failures become DataErrors that name the step and show the
toolkit's log, a stuck conversion is killed at its time limit, and job files are checked before they are run."""
from pathlib import Path

import pytest

from dsops.core.errors import DataError, UsageError
from dsops.export import rknn_convert, rknn_env
from dsops.export.config import RknnConfig


def _job(tmp_path: Path, onnx: Path) -> dict:
    return rknn_convert.make_job(RknnConfig(), onnx, tmp_path / "m.rknn", tmp_path / "dataset.txt", tmp_path,
                                 [], [])


def test_a_toolkit_failure_names_the_step_and_shows_the_log(rknn_py, tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"this is not an onnx model")
    (tmp_path / "dataset.txt").write_text("")
    with pytest.raises(DataError) as e:
        rknn_convert.run_job(_job(tmp_path, bad), rknn_py, tmp_path / "work", timeout_s=600)
    msg = str(e.value)
    assert "RKNN load_onnx failed" in msg and "toolkit 2." in msg
    assert "last lines of its log" in msg and str(tmp_path / "work" / "rknn.log") in msg
    assert "fix: re-export the ONNX model" in msg


def test_a_conversion_past_its_time_limit_is_killed(rknn_py, tmp_path):
    (tmp_path / "m.onnx").write_bytes(b"x")
    with pytest.raises(DataError, match="did not finish within 1 s"):
        rknn_convert.run_job(_job(tmp_path, tmp_path / "m.onnx"), rknn_py, tmp_path / "work", timeout_s=1)


def test_a_job_that_breaks_its_schema_is_refused_before_running(tmp_path):
    cfg = RknnConfig(target_platform="rk3399")
    with pytest.raises(UsageError, match="config.target_platform"):
        rknn_convert.make_job(cfg, tmp_path / "m.onnx", tmp_path / "m.rknn", tmp_path / "d.txt", tmp_path, [], [])


def test_job_paths_are_absolute_because_the_worker_runs_in_its_own_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    job = rknn_convert.make_job(RknnConfig(), Path("out/m.onnx"), Path("out/m.rknn"), Path("out/d.txt"),
                                Path("out/work"), [Path("out/in0.npy")], [])
    assert job["onnx"] == str(tmp_path / "out" / "m.onnx") and job["rknn"] == str(tmp_path / "out" / "m.rknn")
    assert job["build"]["dataset"] == str(tmp_path / "out" / "d.txt")
    assert job["simulate"]["inputs"] == [str(tmp_path / "out" / "in0.npy")]
    assert job["result"] == str(tmp_path / "out" / "work" / "result.json")


def test_the_environment_reports_its_toolkit_and_pins(rknn_py):
    v = rknn_env.probe(rknn_py)
    assert v["rknn-toolkit2"] in ("2.5.0", "2.3.2")
    # as versions, not strings: "1.9.0" <= "1.18.0" is False as text; packaging comes with pytest
    from packaging.version import Version

    assert Version(v["numpy"]).release[:2] == (1, 26) and Version(v["onnx"]) <= Version("1.18.0")


def test_a_missing_environment_says_how_to_create_it(tmp_path):
    with pytest.raises(DataError, match="no RKNN Toolkit 2 environment") as e:
        rknn_env.resolve_python(str(tmp_path / "nowhere"))
    assert "dsops rknn setup" in str(e.value)
