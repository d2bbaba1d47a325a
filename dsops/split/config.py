"""The split configuration: per-subset targets, seed, validation carve-out, grouping and near-duplicate settings.

Defaults reproduce the ADG-YOLO paper's proportions (Drones 2025, 9, 707, Table 1): the custom-target subset has
2136 train / 534 test images (test = 534/2670 = 20 %), the generalization subset 2363 train / 301 test
(test = 301/2664). A number below 1 is a fraction of the subset (test) or of what is left after test (val); a
whole number of 1 or more is an image count.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

from dsops.core.errors import UsageError
from dsops.similarity.duplicates import DedupeConfig

PAPER_TEST = {"custom": 534 / 2670, "generalization": 301 / 2664}

# A frame of a video or image sequence: ``clip12_000341.jpg`` -> group ``clip12``, ``DJI_0042_000017.jpg`` ->
# ``DJI_0042``. The clip name must end in a digit and the frame number follow an underscore, so still-photo names
# (``IMG_1234.jpg``, dsops synth's ``synth_000012.jpg``) and stock-photo ids (``...-260nw-438990676``) are not
# taken for frames of one clip.
DEFAULT_SEQUENCE_PATTERN = r"^(?P<group>.*\d)_(?P<frame>\d{3,})$"


@dataclass(frozen=True)
class SubsetTarget:
    test: float = 0.2          # < 1: fraction of the subset; >= 1: image count
    val: float = 0.1           # < 1: fraction of what test leaves; >= 1: image count (training's validation and
                               # the INT8 export's calibration images come from it)
    extra_test_classes: tuple[str, ...] = ()   # the paper added extra images of chosen classes to test
    extra_test: int = 0        # how many extra images (of those classes) move from train to test

    def counts(self, n: int) -> tuple[int, int]:
        """(test, val) image counts for a subset of ``n`` images."""
        test = amount(self.test, n)
        val = amount(self.val, n - test)
        if test + val > n:
            raise UsageError(f"test ({test}) + val ({val}) exceed the subset's {n} images",
                             fix="lower the test/val counts in the split config")
        return test, val


@dataclass(frozen=True)
class NearDuplicateConfig:
    """Near-duplicate links for the split; the fields after ``enabled`` are those of
    dsops.similarity.duplicates.DedupeConfig."""

    enabled: bool = True
    threshold: int = 10        # hash distance (of 64 bits) at or under which two images are candidates
    verify: bool = True        # geometric check of candidates (ORB + RANSAC)
    min_inliers: int = 30      # inliers that confirm a candidate

    def to_dict(self) -> dict:
        return asdict(self)

    def dedupe_config(self) -> DedupeConfig:
        return DedupeConfig(threshold=self.threshold, verify=self.verify, min_inliers=self.min_inliers)


@dataclass(frozen=True)
class SplitConfig:
    seed: int = 0
    subsets: dict[str, SubsetTarget] = field(default_factory=lambda: {
        name: SubsetTarget(test=frac) for name, frac in PAPER_TEST.items()})
    # Subset of an image the manifest leaves open: the first rule whose classes include one of its box classes.
    subset_rules: dict[str, tuple[str, ...]] = field(default_factory=lambda: {
        "custom": ("drone1", "drone2", "drone3"), "generalization": ("drone", "Drone")})
    # subset of images no ingest tag, class rule or source places (a user's own classes): the custom targets;
    # None makes such an image an error
    default_subset: str | None = "custom"
    sequence_pattern: str | None = DEFAULT_SEQUENCE_PATTERN
    near_duplicates: NearDuplicateConfig = field(default_factory=NearDuplicateConfig)
    keep: bool = False   # keep the manifest's own split (folders at ingest) and only report its leakage

    def target(self, subset: str) -> SubsetTarget:
        if subset not in self.subsets:
            raise UsageError(f"the split config has no targets for subset {subset!r}",
                             fix=f"add `subsets: {{{subset}: {{test: 0.2}}}}` to the split config")
        return self.subsets[subset]

    def to_dict(self) -> dict:
        return {
            "seed": self.seed,
            "subsets": {k: {"test": v.test, "val": v.val, "extra_test_classes": list(v.extra_test_classes),
                            "extra_test": v.extra_test} for k, v in self.subsets.items()},
            "subset_rules": {k: list(v) for k, v in self.subset_rules.items()},
            "default_subset": self.default_subset,
            "sequence_pattern": self.sequence_pattern,
            "near_duplicates": self.near_duplicates.to_dict(),
            "keep": self.keep,
        }

    @classmethod
    def from_dict(cls, d: dict | None) -> "SplitConfig":
        """Build from a dict already validated against schemas/split-config.schema.json; absent keys default."""
        d = dict(d or {})
        base = cls()
        subsets = dict(base.subsets)
        for name, t in (d.get("subsets") or {}).items():
            default = subsets.get(name, SubsetTarget())
            subsets[name] = SubsetTarget(
                test=float(t.get("test", default.test)), val=float(t.get("val", default.val)),
                extra_test_classes=tuple(t.get("extra_test_classes", default.extra_test_classes)),
                extra_test=int(t.get("extra_test", default.extra_test)))
        rules = base.subset_rules
        if "subset_rules" in d:
            rules = {k: tuple(v) for k, v in d["subset_rules"].items()}
        nd = d.get("near_duplicates") or {}
        return cls(
            seed=int(d.get("seed", base.seed)), subsets=subsets, subset_rules=rules,
            default_subset=d.get("default_subset", base.default_subset),
            sequence_pattern=d.get("sequence_pattern", base.sequence_pattern),
            near_duplicates=NearDuplicateConfig(**{**NearDuplicateConfig().to_dict(), **nd}),
            keep=bool(d.get("keep", base.keep)))


def load_split_config(path: str | os.PathLike | None) -> SplitConfig:
    """Read and validate a split config YAML; ``None`` gives the paper's defaults."""
    if path is None:
        return SplitConfig()
    from dsops.core.schema import load_config

    return SplitConfig.from_dict(load_config(path, "split-config"))


def amount(value: float, n: int) -> int:
    """Images a split size means in a set of ``n``: a fraction below 1, else a whole count (at most ``n``)."""
    if value < 0:
        raise UsageError(f"a split size cannot be negative ({value})", fix="use a fraction in [0, 1) or a count")
    if value < 1:
        # Round half up, not to even, so 0.5 of 5 images is 3 on every platform.
        return min(n, int(value * n + 0.5))
    if not float(value).is_integer():
        raise UsageError(f"a split count must be a whole number, got {value}", fix="use e.g. 301, or 0.113")
    return min(n, int(value))
