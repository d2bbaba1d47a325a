"""The split's own links: frames of one clip (sequence) and images the manifest groups, on top of the duplicate
links of dsops.similarity; dsops.similarity.groups turns all of them into the groups that land on one side."""
from __future__ import annotations

import re
from collections import defaultdict
from pathlib import PurePosixPath
from typing import Sequence

from dsops.core.errors import UsageError
from dsops.core.types import Sample
from dsops.similarity.groups import Link, star_links


def sequence_key(sample: Sample, pattern: re.Pattern) -> str | None:
    """``clip12_000341.jpg`` -> ``SOURCE:DIR/clip12``: frames of one clip in one folder of one source."""
    p = PurePosixPath(sample.image)
    m = pattern.match(p.stem)
    if not m:
        return None
    return f"{sample.source}:{p.parent}/{m.group('group')}"


def compile_sequence_pattern(pattern: str | None) -> re.Pattern | None:
    if not pattern:
        return None
    try:
        rx = re.compile(pattern)
    except re.error as e:
        raise UsageError(f"sequence_pattern is not a valid regular expression: {e}",
                         fix=r"e.g. ^(?P<group>.+)_(?P<frame>\d{3,})$") from None
    if "group" not in rx.groupindex:
        raise UsageError("sequence_pattern has no (?P<group>...) part naming the clip",
                         fix=r"e.g. ^(?P<group>.+)_(?P<frame>\d{3,})$")
    return rx


def sequence_links(samples: Sequence[Sample], pattern: str | None) -> list[Link]:
    rx = compile_sequence_pattern(pattern)
    if rx is None:
        return []
    by_clip: dict[str, list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        key = sequence_key(s, rx)
        if key is not None:
            by_clip[key].append(i)
    return [link for idx in by_clip.values() if len(idx) > 1 for link in star_links(idx, "sequence")]


def manifest_group_links(samples: Sequence[Sample]) -> list[Link]:
    by_group: dict[str, list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        if s.group:
            by_group[s.group].append(i)
    return [link for idx in by_group.values() if len(idx) > 1 for link in star_links(idx, "group")]
