"""Findings are filed one way: dsops.core.codes gives every code its severity and fix, and every reader reports
through its Reporter (no module builds a Finding by hand), so formats need nothing from ingest."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

import dsops
from dsops.core.codes import CODES, Reporter, finding
from dsops.core.findings import Severity
from dsops.pipeline.imports import import_closure

PACKAGE = Path(dsops.__file__).parent


def test_a_finding_takes_severity_and_fix_from_its_code():
    f = finding("box-degenerate", "a.txt", "box 0 has width 0", line=3, image="a.jpg")
    assert (f.severity, f.fix, f.line, f.image) == (Severity.ERROR, CODES["box-degenerate"].fix, 3, "a.jpg")
    assert finding("box-degenerate", "a.txt", "m", fix="do this").fix == "do this"
    with pytest.raises(KeyError, match="unknown finding code 'box-degnerate'.*dsops/core/codes.py"):
        finding("box-degnerate", "a.txt", "m")


def test_the_reporter_marks_images_an_error_names():
    seen = []
    rep = Reporter(seen.append)
    rep("box-clipped", "a.txt", "clipped", image="a.jpg")                 # a warning: kept
    rep("image-corrupt", "b.jpg", "does not decode", image="b.jpg")      # an error: quarantines b.jpg
    rep("annotation-malformed", "c.txt", "bad line", line=2)              # an error naming no image
    assert [f.code for f in seen] == ["box-clipped", "image-corrupt", "annotation-malformed"]
    assert rep.errors == {"b.jpg": {"image-corrupt"}} and rep.findings == []
    alone = Reporter()
    alone("layout-info", "list.txt", "resolved by name")
    assert [f.severity for f in alone.findings] == [Severity.INFO]


def test_no_module_builds_a_finding_by_hand():
    hand = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.relative_to(PACKAGE).as_posix() in ("core/codes.py", "core/findings.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "Finding":
                hand.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert not hand, f"build findings with dsops.core.codes.finding / Reporter, not Finding(...): {hand}"


def test_formats_need_nothing_from_ingest():
    assert not [m for m in import_closure("dsops.formats") if m.startswith("dsops.ingest")]
