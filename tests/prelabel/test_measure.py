"""benchmarks/prelabel.py's arithmetic: the correction classes and the untouched-image share, on known boxes."""
from __future__ import annotations

import numpy as np

from dsops.core.types import Box
from dsops.prelabel.measure import classify, load_dataset, measure, table
from tests.prelabel.test_prelabel import FakeBackend, _images, labelimg_save


def test_classify_ok_move_relabel_missed_false():
    truth = np.array([[10, 10, 50, 50], [60, 60, 100, 100], [0, 0, 8, 8], [200, 200, 240, 240]], float)
    tcls = ["a", "a", "b", "a"]
    pred = np.array([[10, 10, 50, 51],      # IoU 0.976 -> ok
                     [65, 60, 105, 100],    # IoU 0.78 -> move
                     [200, 200, 240, 240],  # same place, other class -> relabel
                     [300, 300, 310, 310]], float)  # nothing there -> false
    kinds, false = classify(truth, tcls, pred, ["a", "a", "b", "a"])
    assert kinds == ["ok", "move", "missed", "relabel"] and false == 1
    assert classify(truth[:0], [], pred[:1], ["a"]) == ([], 1)
    assert classify(truth[:1], ["a"], pred[:0], []) == (["missed"], 0)


def test_measure_a_labelimg_folder(tmp_path):
    """The fake model's boxes as the truth (rounded as LabelImg stores them) for a, b; c has a box it misses."""
    imgs = _images(tmp_path / "ds")
    classes = ["drone1", "drone2", "drone3"]
    labelimg_save("voc", tmp_path / "ds" / "a.xml", imgs["a"],
                  [Box(0, 10, 13, 60, 50), Box(1, 80, 20, 121, 70), Box(2, 1, 90, 30, 120)], classes)
    labelimg_save("voc", tmp_path / "ds" / "b.xml", imgs["b"], [Box(1, 41, 41, 91, 81)], classes)   # exact
    labelimg_save("voc", tmp_path / "ds" / "c.xml", imgs["c"], [Box(0, 5, 5, 40, 40)], classes)     # missed
    m, samples, what = load_dataset(tmp_path / "ds")
    assert len(samples) == 5 and what.startswith("folder")          # d, e: no annotation = background truth
    res = measure(FakeBackend(), m, samples, confs=(0.25, 0.6))
    lo, hi = res["by_conf"]
    assert lo["counts"] == {"ok": 4, "move": 0, "relabel": 0, "missed": 1}
    assert lo["false"] == 3 and lo["predicted_boxes"] == 7            # d: 2, e: 1 are false
    assert lo["untouched_images"] == 2 and lo["images"] == 5           # a, b
    assert hi["counts"] == {"ok": 2, "move": 0, "relabel": 0, "missed": 3} and hi["false"] == 2
    assert hi["untouched_images"] == 1                                   # b only (a lost two boxes)
    assert "| 0.25 | 5 | 4 (80.0%)" in table(res)
