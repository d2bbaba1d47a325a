"""`validate`: check sources (a dry-run ingest) or an existing manifest against the files on disk."""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from dsops.core.boxrules import check_box
from dsops.core.codes import Reporter
from dsops.core.manifest import Manifest
from dsops.core.progress import progress_bar
from dsops.ingest import images
from dsops.ingest.report import DroppedBox, Quarantined, Report


def validate(target, *, decode: bool = True, progress: bool = True, **options) -> Report:
    """``target``: a Manifest, a manifest path (.jsonl), a SourceSpec or a list of them."""
    from dsops.ingest.ingest import SourceSpec, ingest

    if isinstance(target, (str, os.PathLike)) and str(target).endswith(".jsonl"):
        target = Manifest.read(target)
    if isinstance(target, Manifest):
        return validate_manifest(target, decode=decode, progress=progress)
    specs = [target] if isinstance(target, SourceSpec) else list(target)
    name = options.pop("name", None) or "validate"
    return ingest(specs, name=name, decode=decode, progress=progress, **options)[1]


def validate_manifest(manifest: Manifest, *, decode: bool = True, progress: bool = True) -> Report:
    """Every sample's image still exists, has the recorded bytes and size, and every box is a valid box."""
    t0 = time.perf_counter()
    report = Report(manifest.name, {"manifest": manifest.name, "version": manifest.version, "decode": decode})
    roots = {s.name: Path(s.root) for s in manifest.sources}
    # the link rule the manifest was ingested with (strict: a symlinked file pointing out of its root is refused)
    follow = manifest.meta.get("ingest", {}).get("config", {}).get("follow_links", True)

    def one(s):
        path = manifest.image_path(s)
        if not (path.exists() or path.is_symlink()):
            return None
        return images.check(path, (roots[s.source], path.parent), decode=decode, follow_links=follow)

    with ThreadPoolExecutor(max_workers=max(1, min(8, os.cpu_count() or 1))) as pool:
        infos = list(progress_bar(pool.map(one, manifest.samples), total=len(manifest.samples), desc="validating",
                                  unit="img", enabled=progress and len(manifest.samples) >= 500))

    for s, info in zip(manifest.samples, infos):
        reporter = Reporter(lambda f, src=s.source: report.findings.append((src, f)))

        def rep(code, message, *, file=None, element=None, s=s, reporter=reporter):
            reporter(code, file or s.image, message, element=element, image=s.image)

        report.images_seen += 1
        if info is None:
            rep("image-missing", f"{manifest.image_path(s)} does not exist")
        else:
            for code, msg in info.problems:
                rep(code, msg)
            if info.sha256 and info.sha256 != s.sha256:
                rep("image-changed", f"sha256 is {info.sha256[:12]}, the manifest has {s.sha256[:12]}")
            elif info.width is not None and (info.width, info.height) != (s.width, s.height):
                rep("image-changed", f"size is {info.width}x{info.height}, the manifest has {s.width}x{s.height}")
        reasons: list[str | None] = []
        for i, b in enumerate(s.boxes):
            report.boxes_seen += 1
            where = dict(file=s.annotation or s.image, element=f"boxes[{i}]")
            if not 0 <= b.cls < len(manifest.classes):
                rep("class-id-out-of-range", f"box {i} has class {b.cls}; the manifest has "
                    f"{len(manifest.classes)} classes", **where)
                reasons.append("class-id-out-of-range")
                continue
            # ingest's rules with no tolerance: a manifest's boxes were clipped when it was made
            check = check_box(i, b.cls, b.xyxy, s.width, s.height, kept=s.boxes[:i], label=manifest.classes[b.cls])
            for code, message in check.findings:
                rep(code, message, **where)
            reasons.append(check.drop)
        errors = sorted(reporter.errors.get(s.image, ()))
        if errors:
            report.quarantined.append(Quarantined(s.source, s.image, errors, s.annotation))
        else:
            report.images_accepted += 1
        for i, (b, r) in enumerate(zip(s.boxes, reasons)):
            if errors or r is not None:
                report.dropped.append(DroppedBox(s.source, s.annotation or s.image, r or "image-quarantined",
                                                 s.image, element=f"boxes[{i}]"))
            else:
                report.boxes_kept += 1
        if not errors and not s.boxes:
            report.background += 1
    report.manifest_version = manifest.content_hash()
    report.elapsed_s = time.perf_counter() - t0
    return report
