"""The board runtime cannot run here (no NPU, no rknn-toolkit-lite2 on x86); check what can be: it imports without
torch or the toolkit, and it finds the input size the model was exported at."""
import json
import subprocess
import sys


def test_board_module_imports_with_numpy_only_deps():
    code = ("import sys; import dsops.export.rknn_lite as m; "
            "bad = [k for k in ('torch', 'rknn', 'rknnlite', 'onnxruntime') if k in sys.modules]; "
            "print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_input_size_comes_from_the_export_manifest(tmp_path):
    from dsops.export.rknn_lite import imgsz_from_export

    model = tmp_path / "model-rk3588-int8.rknn"
    model.write_bytes(b"")
    assert imgsz_from_export(model) is None
    (tmp_path / "export.json").write_text(json.dumps({"config": {"imgsz": 320}}))
    assert imgsz_from_export(model) == 320
