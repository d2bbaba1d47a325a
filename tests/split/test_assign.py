"""Group assignment and targets, on plain Manifest objects (no images: near-duplicate search off)."""
from collections import Counter

import pytest

from dsops.core import Box, DataError, Manifest, Sample, Source
from dsops.split import SplitConfig, SubsetTarget, split_manifest
from dsops.split.config import NearDuplicateConfig, PAPER_TEST

NO_NEAR = NearDuplicateConfig(enabled=False)


def _manifest(n=300, classes=("drone",), subset="generalization", name_fmt="img{i:04d}.jpg", **kw):
    samples = []
    for i in range(n):
        side = (20, 60, 200)[i % 3]           # small, medium, large boxes in equal shares
        cls = (i // 3) % len(classes)  # independent of the size
        samples.append(Sample(name_fmt.format(i=i), f"{i:064x}", 640, 480, (Box(cls, 10, 10, 10 + side, 10 + side),),
                              "s", None, **kw))
    return Manifest("t", list(classes), [Source("s", "/nowhere", "yolo", subset)], samples)


def test_paper_proportions_hit_exact_counts():
    m = _manifest(2664)
    out, rep = split_manifest(m, SplitConfig(near_duplicates=NO_NEAR))
    # the paper's test share, and val = 10 % of the paper's train (its calibration images come from a val split)
    assert [rep.counts("generalization", k) for k in ("train", "val", "test")] == [2127, 236, 301]
    custom = _manifest(2670, classes=("drone1", "drone2", "drone3"), subset="custom")
    _, rep = split_manifest(custom, SplitConfig(near_duplicates=NO_NEAR))
    assert [rep.counts("custom", k) for k in ("train", "val", "test")] == [1922, 214, 534]
    assert PAPER_TEST["generalization"] == 301 / 2664


def test_same_input_gives_byte_identical_output(tmp_path):
    m = _manifest(500)
    cfg = SplitConfig(seed=3, near_duplicates=NO_NEAR)
    a, _ = split_manifest(m, cfg)
    b, _ = split_manifest(m, cfg)
    a.write(tmp_path / "a.jsonl")
    b.write(tmp_path / "b.jsonl")
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
    c, _ = split_manifest(m, SplitConfig(seed=4, near_duplicates=NO_NEAR))
    assert [s.split for s in c] != [s.split for s in a]


def test_stratified_by_class_and_box_size():
    m = _manifest(900, classes=("drone1", "drone2", "drone3"), subset="custom")
    out, _ = split_manifest(m, SplitConfig(near_duplicates=NO_NEAR))
    test = Counter((s.boxes[0].cls, s.boxes[0].width) for s in out if s.split == "test")
    # 9 strata of 100 images each; 20 % test -> 20 of each, give or take one
    assert len(test) == 9 and all(19 <= v <= 21 for v in test.values()), test


def test_sequences_and_manifest_groups_stay_together():
    m = _manifest(400)
    frames = [s.replace(image=f"clip{i // 20}_{i:06d}.jpg") for i, s in enumerate(m.samples)]  # 20 clips of 20
    m = m.with_samples(frames)
    out, rep = split_manifest(m, SplitConfig(near_duplicates=NO_NEAR))
    by_clip = {}
    for s in out:
        by_clip.setdefault(s.image.split("_")[0], set()).add(s.split)
    assert all(len(v) == 1 for v in by_clip.values())
    # the target is round(0.11299 * 400) = 45; whole clips of 20 allow 40 or 60, and 40 is nearer
    assert rep.counts("generalization", "test") == 40
    assert rep.leakage["clean"] and rep.to_dict()["groups"]["multi_image_groups"] == 20


def test_manifest_groups_and_exact_duplicates_stay_together():
    m = _manifest(200)
    s = m.samples
    s = [x.replace(group="g1") if i < 10 else x for i, x in enumerate(s)]
    s[50] = s[50].replace(sha256=s[51].sha256)   # same bytes, two names
    out, rep = split_manifest(m.with_samples(s), SplitConfig(near_duplicates=NO_NEAR))
    assert len({x.split for x in out.samples[:10]}) == 1
    assert out.samples[50].split == out.samples[51].split
    assert rep.to_dict()["groups"]["links"] == {"exact": 1, "group": 9}


def test_validation_carved_from_train_and_extra_test():
    m = _manifest(1000, classes=("drone1", "drone2", "drone3"), subset="custom")
    cfg = SplitConfig(subsets={"custom": SubsetTarget(test=0.2, val=100, extra_test_classes=("drone3",),
                                                       extra_test=30)}, near_duplicates=NO_NEAR)
    out, rep = split_manifest(m, cfg)
    splits = Counter(s.split for s in out)
    assert splits == {"train": 700 - 30, "val": 100, "test": 200 + 30}
    assert rep.to_dict()["extra_test"]["custom"]["moved"] == 30


def test_subset_from_class_rule_and_unresolved_is_an_error():
    m = _manifest(10, classes=("drone2",), subset=None)
    out, rep = split_manifest(m, SplitConfig(near_duplicates=NO_NEAR))
    assert {s.subset for s in out} == {"custom"} and rep.to_dict()["subsets_from"] == {"class rule": 10}
    odd = _manifest(10, classes=("bird",), subset=None)
    out, rep = split_manifest(odd, SplitConfig(near_duplicates=NO_NEAR))  # a user's own classes: the default
    assert {s.subset for s in out} == {"custom"} and rep.to_dict()["subsets_from"] == {"default (custom)": 10}
    with pytest.raises(DataError, match="no subset.*default_subset: null"):
        split_manifest(odd, SplitConfig(near_duplicates=NO_NEAR, default_subset=None))


def test_background_images_follow_their_source():
    """A LabelImg folder of class `drone` with photos that have no box: those take the folder's subset."""
    boxed = _manifest(20, subset=None).samples
    empty = [Sample(f"negative_{i}.jpg", f"{i + 100:064x}", 640, 480, (), "s", None) for i in range(5)]
    m = Manifest("t", ["drone"], [Source("s", "/nowhere", "voc", None)], boxed + empty)
    out, rep = split_manifest(m, SplitConfig(near_duplicates=NO_NEAR, default_subset=None))
    assert {s.subset for s in out} == {"generalization"}
    assert rep.to_dict()["subsets_from"] == {"class rule": 20, "its source's": 5}
