"""Exact and near duplicates on generated photos with planted copies; the Hamming search against brute force."""
import numpy as np
import pytest

from dsops.core import Box, Manifest, Sample, Source
from dsops.core.io import sha256_file
from dsops.curate import dedupe
from dsops.similarity import duplicates, phash, plant
from dsops.similarity.search import hamming, radius_pairs


@pytest.mark.parametrize("radius", [0, 3, 8, 10, 13])
def test_multi_index_search_equals_brute_force(radius):
    rng = np.random.default_rng(radius)
    base = rng.integers(0, 2 ** 64 - 1, size=400, dtype=np.uint64, endpoint=True)
    near = base.copy()
    for i in range(len(near)):  # 0-15 flipped bits: pairs on both sides of every radius
        for bit in rng.choice(64, rng.integers(0, 16), replace=False):
            near[i] ^= np.uint64(1) << np.uint64(int(bit))
    codes = np.concatenate([base, near])
    q, e, d = radius_pairs(codes, codes, radius)
    bq, be = np.nonzero(hamming(codes[:, None], codes[None, :]) <= radius)
    assert set(zip(q.tolist(), e.tolist())) == set(zip(bq.tolist(), be.tolist()))
    assert (d == hamming(codes[q], codes[e])).all()


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """30 synthetic 320x240 photos (drones on procedural skies, fields, cities) as a manifest."""
    import cv2

    from dsops.synth import SynthConfig, render_image

    root = tmp_path_factory.mktemp("photos")
    cfg = SynthConfig(camera=SynthConfig().camera.with_size(320, 240), classes=("drone1", "drone2"), seed=7)
    samples = []
    for i in range(30):
        rgb, objects, _ = render_image(cfg, i)
        path = root / f"photo{i:02d}.jpg"
        cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])
        boxes = tuple(Box(cfg.classes.index(o.cls), *o.box.xyxy) for o in objects)
        samples.append(Sample(path.name, sha256_file(path), 320, 240, boxes, "photos", None, "custom"))
    return Manifest("photos", list(cfg.classes), [Source("photos", str(root), "synth", "custom")], samples)


@pytest.fixture(scope="module")
def planted(photos, tmp_path_factory):
    return plant.plant(photos, tmp_path_factory.mktemp("planted"), 18, seed=0)


def test_every_planted_copy_is_found_and_nothing_else(planted, tmp_path):
    m, pairs = planted
    res = duplicates.find_duplicates(m, duplicates.DedupeConfig(), cache=tmp_path / "cache.json")
    got = {frozenset((m.samples[p.a].key, m.samples[p.b].key)) for p in res.near}
    want = {frozenset((p.original, p.copy)) for p in pairs}
    assert want <= got, sorted(map(sorted, want - got))
    assert got == want                        # no pair between two different photos
    assert plant.recall(res.links(), m, pairs)["recall"] == 1.0
    assert len(res.clusters) == len(pairs) and all(len(c) == 2 for c in res.clusters)
    # the copies' boxes were carried through their transforms, so no copy is a label conflict
    assert res.conflicts == []


def test_hash_distance_alone_misses_crops_at_a_tight_radius(planted):
    """Why windows: a 5 % one-side crop moves every DCT frequency; full-image hashes alone lose it."""
    m, pairs = planted
    hashes = duplicates.hash_manifest(m)
    index = {s.key: i for i, s in enumerate(m.samples)}
    crops = [p for p in pairs if p.transform == "crop5-left"]
    full_only = [int(hamming(hashes[index[p.original], 0], hashes[index[p.copy], 0])) for p in crops]
    windowed = [min(int(hamming(hashes[index[p.original], 0], hashes[index[p.copy]]).min()),
                    int(hamming(hashes[index[p.copy], 0], hashes[index[p.original]]).min())) for p in crops]
    assert max(windowed) <= 10 and max(full_only) > max(windowed)


def test_label_conflicts_flag_disagreeing_copies(planted, tmp_path):
    m, pairs = planted
    index = {s.key: i for i, s in enumerate(m.samples)}
    p = next(p for p in pairs if p.transform == "crop4" and m.samples[index[p.copy]].boxes)
    i = index[p.copy]
    flipped = m.samples[i].replace(boxes=[Box(1 - b.cls, *b.xyxy) for b in m.samples[i].boxes])
    # the same photo (same bytes) listed again by a second source, its boxes lost: an exact duplicate whose count
    # disagrees (the photo must have boxes, or the two would agree)
    j = next(k for k, s in enumerate(m.samples) if s.source == "photos" and s.boxes and k != i)
    unlabelled_copy = m.samples[j].replace(source="exact", boxes=())
    bad = Manifest(m.name, m.classes, m.sources + [Source("exact", m.source("photos").root, "synth")],
                   m.samples[:i] + [flipped] + m.samples[i + 1:] + [unlabelled_copy])
    res = duplicates.find_duplicates(bad, cache=tmp_path / "c.json")
    got = {(c["reason"], c["kind"], frozenset((c["a"], c["b"]))) for c in res.conflicts}
    assert len(res.exact) == 1
    assert got == {("near", "class", frozenset((p.original, p.copy))),
                   ("exact", "count", frozenset((m.samples[j].key, unlabelled_copy.key)))}
    doc = dedupe.dedupe_report(bad, res, duplicates.DedupeConfig())
    from dsops.core.schema import validate

    validate(doc, "dedupe-report")


def test_cache_makes_the_second_run_read_no_image(planted, tmp_path, monkeypatch):
    m, _ = planted
    first = duplicates.find_duplicates(m, cache=tmp_path / "cache.json")

    def no_reading(*a, **k):
        raise AssertionError("hashed or decoded again despite the cache")

    monkeypatch.setattr(phash, "hash_file", no_reading)
    monkeypatch.setattr(duplicates.verify, "features", no_reading)
    second = duplicates.find_duplicates(m, cache=tmp_path / "cache.json")
    assert second.near == first.near
