"""Training items: letterbox, mosaic, per-(seed, epoch, index) determinism independent of loader workers."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dsops.augment import build_compose, load_pipeline
from dsops.core.manifest import Manifest
from dsops.data import DetectionDataset, build_loader
from dsops.data.dataset import decoded_bytes
from dsops.data.loader import EpochSampler
from dsops.data.mosaic import mosaic4


@pytest.fixture(scope="module")
def manifest(synth_dataset, tmp_path_factory):
    from dsops.ingest import ClassMap, SourceSpec, ingest
    from dsops.synth import CLASSES

    m, _ = ingest([SourceSpec(path=str(synth_dataset / "annotations"), format="voc", subset="custom",
                              images=str(synth_dataset / "images"))], name="synth24",
                  class_map=ClassMap.from_dict({"classes": list(CLASSES)}), progress=False)
    return m.with_samples([s.replace(split="train") for s in m.samples])


def _dataset(m: Manifest, **kw) -> DetectionDataset:
    return DetectionDataset(m, m.samples, 128, augment=True, pipeline=build_compose(load_pipeline(None)),
                            seed=7, **kw)


def test_letterboxed_item_keeps_boxes_on_the_object(manifest):
    ds = DetectionDataset(manifest, manifest.samples, 160, augment=False)
    i = next(k for k, s in enumerate(manifest.samples) if s.boxes)
    img, t, _ = ds[i]
    s = manifest.samples[i]
    r = 160 / max(s.width, s.height)
    pad_y = (160 - round(s.height * r)) // 2
    assert img.shape == (3, 160, 160) and img.dtype == torch.uint8
    assert np.allclose(t[0, 1:].numpy(), np.array(s.boxes[0].xyxy) * r + [0, pad_y, 0, pad_y], atol=1e-3)


def test_mosaic_boxes_stay_inside_and_are_clipped():
    rng = np.random.default_rng(0)
    imgs = [np.full((64, 48, 3), 10 * k, np.uint8) for k in range(4)]
    boxes = [np.array([[k, 0, 0, 48, 64]], np.float32) for k in range(4)]  # each box covers its whole image
    img, xyxy, cls = mosaic4(imgs, boxes, 64, rng)
    assert img.shape == (64, 64, 3)
    assert (xyxy >= 0).all() and (xyxy <= 64).all() and len(xyxy) == len(cls) >= 1
    for (x1, y1, x2, y2), c in zip(xyxy.astype(int), cls):  # each box's pixels come from its own image
        assert (img[y1:y2, x1:x2] == 10 * c).all()


def test_items_depend_only_on_seed_epoch_index(manifest):
    a, b = _dataset(manifest), _dataset(manifest)
    for i in (0, 5):
        xa, ta, _ = a[i]
        xb, tb, _ = b[i]
        assert torch.equal(xa, xb) and torch.equal(ta, tb)
    b.set_epoch(1)
    assert not torch.equal(a[0][0], b[0][0])  # a new epoch draws new augmentations


def test_loader_batches_do_not_depend_on_worker_count(manifest):
    batches = []
    for workers in (0, 2):
        ds = _dataset(manifest)
        loader = build_loader(ds, batch=4, workers=workers, shuffle=True, seed=3)
        ds.set_epoch(2)
        loader.sampler.set_epoch(2)
        batches.append([b for b in loader][:2])
    for (xa, ta, ia), (xb, tb, ib) in zip(*batches):
        assert torch.equal(ia, ib) and torch.equal(xa, xb) and torch.equal(ta, tb)


def test_epoch_sampler_shards_a_global_batch_over_ranks():
    one = list(EpochSampler(10, shuffle=True, seed=1, batch=4))
    r0 = list(EpochSampler(10, shuffle=True, seed=1, batch=2, rank=0, world=2))
    r1 = list(EpochSampler(10, shuffle=True, seed=1, batch=2, rank=1, world=2))
    # global batch k of one process == rank 0's batch k + rank 1's batch k
    assert one[:4] == r0[:2] + r1[:2] and one[4:8] == r0[2:4] + r1[2:4]
    assert len(r0) == len(r1) == 6  # 10 padded to 12 so both ranks get full, aligned batches


def test_jpeg_reduction_keeps_the_long_side_at_least_imgsz():
    from dsops.data.dataset import jpeg_reduction

    assert jpeg_reduction(1920, 1080, 640) == 2   # 960 >= 640; 480 would be too small
    assert jpeg_reduction(1920, 1080, 960) == 2 and jpeg_reduction(1920, 1080, 961) == 1
    assert jpeg_reduction(5000, 3000, 320) == 8
    assert jpeg_reduction(320, 240, 320) == 1 and jpeg_reduction(462, 280, 320) == 1


def test_reduced_jpeg_decode_matches_a_full_decode_and_resize(tmp_path):
    import cv2

    from dsops.core.types import Box, Sample, Source
    from dsops.core.image import read_image
    from dsops.data.letterbox import resize_to

    yy, xx = np.mgrid[0:1080, 0:1920]
    img = np.dstack([(xx // 7) % 256, (yy // 5) % 256, ((xx + yy) // 11) % 256]).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "big.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    s = Sample(image="big.jpg", sha256="0" * 64, width=1920, height=1080, source="src",
               boxes=(Box(0, 300.0, 200.0, 900.0, 600.0),))
    m = Manifest("big", ["drone"], [Source("src", str(tmp_path), "voc")], [s])
    ds = DetectionDataset(m, m.samples, 640)
    fast, boxes = ds.load(0)
    full = resize_to(read_image(tmp_path / "big.jpg"), 640, 360)
    assert fast.shape == full.shape == (360, 640, 3)
    assert np.abs(fast.astype(int) - full.astype(int)).mean() < 2.0  # DCT scaling vs area resize: same picture
    assert np.allclose(boxes[0, 1:], [100, 200 / 3, 300, 200])  # boxes scale with the original size


def test_exif_orientation_is_ignored_as_ingest_and_labelimg_do(tmp_path):
    from PIL import Image

    from dsops.core.image import read_image

    pixels = np.zeros((40, 80, 3), np.uint8)
    pixels[:, :40] = 255  # left half white: rotating by EXIF would move it
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 CW to display"
    Image.fromarray(pixels).save(tmp_path / "rot.jpg", exif=exif, quality=95)
    img = read_image(tmp_path / "rot.jpg")
    assert img.shape == (40, 80, 3) and img[:, :30].mean() > 200 and img[:, 50:].mean() < 50


def test_ram_cache_is_filled_once_and_gives_the_same_items(manifest):
    cached, plain = _dataset(manifest, cache=True), _dataset(manifest)
    held = cached.fill_cache(progress=False)
    assert held == sum(c[0].nbytes for c in cached._cache) > 0 and all(c is not None for c in cached._cache)
    for i in (0, 3):
        xa, ta, _ = cached[i]
        xb, tb, _ = plain[i]
        assert torch.equal(xa, xb) and torch.equal(ta, tb)
    assert plain.fill_cache(progress=False) == 0


def test_augmenting_cached_images_leaves_the_cache_as_decoded(manifest):
    # mosaic, letterbox and albumentations must copy, never draw into the cached arrays: those are reused next epoch
    cached = _dataset(manifest, cache=True)
    assert cached.fill_cache(progress=False) == decoded_bytes(manifest.samples, 128)
    before = [img.copy() for img, _ in cached._cache]
    for epoch in range(3):
        cached.set_epoch(epoch)
        for i in range(len(cached)):
            cached[i]
    assert all(np.array_equal(a, img) for a, (img, _) in zip(before, cached._cache))
