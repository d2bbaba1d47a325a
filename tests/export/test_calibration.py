import numpy as np
import pytest

from dsops.core.errors import DataError
from dsops.core.manifest import Manifest
from dsops.export import calibration
from dsops.export.config import CalibConfig
from dsops.export.inputs import prepare
from dsops.inference import letterbox


@pytest.mark.parametrize("strategy", ["random", "stratified"])
def test_a_draw_is_20_validation_images_reproducible_from_the_seed(split_manifest, strategy):
    m = Manifest.read(split_manifest)
    a = calibration.select(m, CalibConfig(strategy=strategy), imgsz=96)
    assert len(a) == 20 and len({s.key for s in a}) == 20
    assert all(s.split == "val" for s in a)
    again = calibration.select(m, CalibConfig(seed=0, strategy=strategy), imgsz=96)
    assert [s.key for s in again] == [s.key for s in a]
    other = calibration.select(m, CalibConfig(seed=1, strategy=strategy), imgsz=96)
    assert {s.key for s in other} != {s.key for s in a}
    # the manifest's line order does not change the draw
    shuffled = m.with_samples(list(reversed(m.samples)))
    assert [s.key for s in calibration.select(shuffled, CalibConfig(strategy=strategy), 96)] == [s.key for s in a]


def test_the_default_draw_is_stratified(split_manifest):
    m = Manifest.read(split_manifest)
    default = calibration.select(m, CalibConfig(), imgsz=96)
    assert [s.key for s in default] == [s.key for s in calibration.select(m, CalibConfig(strategy="stratified"), 96)]
    assert [s.key for s in default] != [s.key for s in calibration.select(m, CalibConfig(strategy="random"), 96)]


def test_stratified_draw_covers_classes_sizes_brightness_and_background(split_manifest):
    m = Manifest.read(split_manifest)
    chosen = calibration.select(m, CalibConfig(count=12, strategy="stratified", seed=3), imgsz=320)
    assert len(chosen) == 12 and all(s.split == "val" for s in chosen)
    strata = [calibration.stratum(s, 0, 320) for s in chosen]
    assert {c for c, _, _ in strata} == {"0", "1", "2", "background"}
    assert {z for _, z, _ in strata} >= {"small", "medium", "large"}
    bright = [calibration.mean_brightness(m.image_path(s)) for s in chosen]
    assert min(bright) < 80 and max(bright) > 180
    assert [s.key for s in calibration.select(m, CalibConfig(count=12, strategy="stratified", seed=3), 320)] == \
        [s.key for s in chosen]


def test_too_few_or_no_validation_images_is_a_clear_error(split_manifest):
    m = Manifest.read(split_manifest)
    with pytest.raises(DataError, match="asked for 31 calibration images but the 'val' split has 30"):
        calibration.select(m, CalibConfig(count=31), 96)
    no_val = m.with_samples([s.replace(split="train") for s in m.samples])
    with pytest.raises(DataError, match="no 'val' images"):
        calibration.select(no_val, CalibConfig(), 96)


def test_prepared_arrays_are_the_inference_letterbox_as_uint8_nchw(split_manifest, tmp_path):
    from dsops.core.image import read_image

    m = Manifest.read(split_manifest)
    samples = m.select(split="val")[:3]
    prepared = prepare(m, samples, 96, tmp_path, verify_sha256=True)
    for p, s in zip(prepared, samples):
        x = p.load()
        assert x.shape == (1, 3, 96, 96) and x.dtype == np.uint8
        img, lb = letterbox(read_image(m.image_path(s)), 96)
        assert np.array_equal(x[0].transpose(1, 2, 0), img)
        assert p.lb == lb and p.sha256 == s.sha256
        assert np.allclose(p.load_float(), x.astype(np.float32) / 255)


def test_an_image_changed_after_ingest_is_refused(split_manifest, tmp_path):
    import shutil

    m = Manifest.read(split_manifest)
    s = m.select(split="val")[0]
    copy = tmp_path / "data"
    shutil.copytree(m.image_path(s).parent, copy)
    (copy / s.image).write_bytes((copy / s.image).read_bytes() + b"x")
    moved = Manifest(m.name, m.classes, [m.sources[0].__class__("toy", str(copy), "yolo")], m.samples)
    with pytest.raises(DataError, match="differ from the manifest's sha256"):
        prepare(moved, [s], 96, tmp_path / "arrays", verify_sha256=True)
