"""Leakage audit: every duplicate pair, clip or manifest group that straddles two splits.

Runs on any manifest with a ``split`` per sample: dsops' own splits (where it must find nothing) and the splits a
dataset ships with (e.g. DroneNet's train.txt / test.txt, read by ingest).
"""
from __future__ import annotations

from collections import Counter, defaultdict
from typing import Sequence

from dsops.core.types import Sample
from dsops.similarity.groups import Link


def audit(samples: Sequence[Sample], links: Sequence[Link]) -> dict:
    """``links``: exact and near links list pairs; sequence and group links are reported per straddling group.
    Images without a split are left out."""
    pairs = []
    by_reason = Counter()
    straddling: dict[tuple[str, str], dict[int, None]] = defaultdict(dict)
    for link in links:
        sa, sb = samples[link.a], samples[link.b]
        if sa.split is None or sb.split is None:
            continue  # an image in no split (e.g. in neither of a dataset's lists) cannot leak
        if link.reason in ("exact", "near"):
            if sa.split != sb.split:
                by_reason[link.reason] += 1
                pair = {"a": sa.key, "b": sb.key, "split_a": sa.split, "split_b": sb.split, "reason": link.reason}
                if link.distance is not None:
                    pair["distance"] = link.distance
                pairs.append(pair)
        else:
            key = (link.reason, _group_name(sa, link))
            straddling[key][link.a] = None
            straddling[key][link.b] = None
    groups = []
    for (reason, name), members in sorted(straddling.items()):
        splits = Counter(samples[i].split for i in members)
        if len(splits) > 1:
            by_reason[reason] += 1
            groups.append({"reason": reason, "group": name, "images": len(members),
                           "splits": {str(k): v for k, v in sorted(splits.items(), key=lambda kv: str(kv[0]))}})
    return {"cross_split_pairs": len(pairs), "straddling_groups": len(groups),
            "by_reason": dict(sorted(by_reason.items())), "pairs": pairs, "groups": groups,
            "clean": not pairs and not groups}


def _group_name(sample: Sample, link: Link) -> str:
    # Star links all start from the group's first member, so its key names the clip / group.
    return sample.group if link.reason == "group" and sample.group else sample.key
