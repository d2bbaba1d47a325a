"""The board runtime cannot run here (no NPU, no rknn-toolkit-lite2 on x86). What can be checked is checked: the
backend drives RKNNLite as its API says (a stand-in module records the calls), takes input size and names from
export.json, ends in the rknn head's post-processing, and the board command prints what it found."""
import json
import sys
import types

import numpy as np
import pytest

from dsops.core.errors import UsageError


class FakeRKNNLite:
    """rknnlite.api.RKNNLite as the board has it: load_rknn / init_runtime / inference / release, 0 for success."""
    NPU_CORE_AUTO, NPU_CORE_0, NPU_CORE_1, NPU_CORE_2, NPU_CORE_0_1, NPU_CORE_0_1_2 = 0, 1, 2, 4, 3, 7
    calls: list = []
    outputs = None

    def load_rknn(self, path):
        self.calls.append(("load_rknn", path))
        return 0

    def init_runtime(self, core_mask=0):
        self.calls.append(("init_runtime", core_mask))
        return 0

    def inference(self, inputs):
        self.calls.append(("inference", inputs[0].shape, inputs[0].dtype))
        return self.outputs

    def release(self):
        self.calls.append(("release",))


def rknn_maps(imgsz: int, nc: int, cell: tuple[int, int], score: float = 0.9):
    """Nine rknn-head maps with one confident box at stride-8 ``cell`` (row, col), 2 cells each side."""
    outs = []
    for stride in (8, 16, 32):
        h = w = imgsz // stride
        box = np.full((1, 64, h, w), -10.0, np.float32)
        cls = np.zeros((1, nc, h, w), np.float32)
        if stride == 8:
            box[0, [2, 16 + 2, 32 + 2, 48 + 2], cell[0], cell[1]] = 10.0   # distance 2 in every direction
            cls[0, 0, cell[0], cell[1]] = score
        outs += [box, cls, cls.sum(1, keepdims=True)]
    return outs


@pytest.fixture
def board(monkeypatch):
    api = types.ModuleType("rknnlite.api")
    api.RKNNLite = FakeRKNNLite
    FakeRKNNLite.calls = []
    monkeypatch.setitem(sys.modules, "rknnlite", types.ModuleType("rknnlite"))
    monkeypatch.setitem(sys.modules, "rknnlite.api", api)
    return FakeRKNNLite


def test_without_the_toolkit_an_rknn_model_says_where_it_runs(tmp_path):
    from dsops.inference import load_backend

    (tmp_path / "m.rknn").write_bytes(b"")
    with pytest.raises(UsageError, match="runs only on the Rockchip board"):
        load_backend(tmp_path / "m.rknn")


def test_the_board_backend_reads_export_json_and_decodes_the_rknn_head(board, tmp_path):
    from dsops.inference import load_backend

    model = tmp_path / "model-rk3588-int8.rknn"
    model.write_bytes(b"")
    (tmp_path / "export.json").write_text(json.dumps({"config": {"imgsz": 64}, "source": {"names": ["drone1"]}}))
    board.outputs = rknn_maps(64, 1, (3, 4))
    backend = load_backend(model, core_mask="0_1_2")
    assert (backend.kind, backend.head, backend.imgsz, backend.names) == ("rknn", "rknn", (64, 64), ["drone1"])
    det = backend.detect(np.zeros((128, 128, 3), np.uint8))   # letterboxed 2x down to 64
    backend.close()
    # cell (3, 4) at stride 8: centre (36, 28) input px, distance 2 cells = 16 px each side; 2x back to original
    assert len(det) == 1 and np.allclose(det.xyxy[0], [40, 24, 104, 88]) and det.conf[0] == pytest.approx(0.9)
    assert board.calls == [("load_rknn", str(model)), ("init_runtime", FakeRKNNLite.NPU_CORE_0_1_2),
                           ("inference", (1, 64, 64, 3), np.uint8), ("release",)]


def test_the_board_command_prints_one_json_line_per_image(board, tmp_path, capsys):
    import cv2

    from dsops.inference.rknn_lite import main

    model = tmp_path / "m.rknn"
    model.write_bytes(b"")
    board.outputs = rknn_maps(64, 1, (3, 4))
    img = tmp_path / "frame.png"
    cv2.imwrite(str(img), np.zeros((64, 64, 3), np.uint8))
    assert main([str(model), str(img), "--imgsz", "64"]) == 0
    line = json.loads(capsys.readouterr().out)
    assert line["image"] == str(img) and [d["xyxy"] for d in line["detections"]] == [[20.0, 12.0, 52.0, 44.0]]
    assert main([str(model), str(tmp_path / "missing.png"), "--imgsz", "64"]) == 1
