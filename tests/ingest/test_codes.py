"""Every validation code, provoked by a crafted bad file: right code, severity, place, and what happens to the image.

The last test checks that every code in dsops/core/codes.py is exercised here."""
import io
import json
import os
import re
from pathlib import Path

import pytest
from PIL import Image

from dsops.core.findings import Severity
from dsops.ingest import CODES, ClassMap, SourceSpec, ingest, validate


def run(*specs, class_map=None, **kw):
    m, r = ingest([SourceSpec(**s) if isinstance(s, dict) else s for s in specs], name="t", class_map=class_map,
                  progress=False, **kw)
    assert r.balanced, r.counts()
    return m, r


def expect(report, code, *, image=None, line=None, element=None, quarantined=None):
    """The finding for ``code`` (its severity is the one in CODES) and whether ``image`` was quarantined."""
    hits = [f for _, f in report.findings if f.code == code and (image is None or f.image == image)]
    assert hits, f"no {code} among {[f.code for _, f in report.findings]}"
    f = hits[0]
    assert f.severity == CODES[code].severity
    if f.severity != Severity.INFO:
        assert f.fix or CODES[code].fix == "", code
    if line is not None:
        assert f.line == line
    if element is not None:
        assert f.element == element
    if quarantined is not None and image is not None:
        assert ({q.image for q in report.quarantined if image == q.image} != set()) == quarantined
    return f


def accepted(m):
    return {s.image: s for s in m.samples}


# --- images -------------------------------------------------------------------------------------------------
def test_corrupt_images(yolo_ds, tmp_path):
    spec = yolo_ds({"ok": "0 0.5 0.5 0.2 0.2", "bad": "0 0.5 0.5 0.2 0.2", "badpng": None})
    img = Path(spec["images"])
    (img / "bad.jpg").write_bytes(b"\xff\xd8\xff\xe0" + os.urandom(500) + b"\xff\xda" + os.urandom(50) + b"\xff\xd9")
    png = io.BytesIO()
    Image.new("RGB", (32, 32), "red").save(png, "PNG")
    data = bytearray(png.getvalue())
    idat = data.index(b"IDAT") + 4
    data[idat:idat + 20] = b"\x00" * 20  # a broken zlib stream, the file still ends with IEND
    (img / "badpng.png").write_bytes(bytes(data))
    (img / "badpng.jpg").unlink()
    m, r = run(spec)
    expect(r, "image-corrupt", image="images/bad.jpg", quarantined=True)
    expect(r, "image-corrupt", image="images/badpng.png", quarantined=True)
    assert set(accepted(m)) == {"images/ok.jpg"}
    assert r.counts()["boxes"]["dropped_by_reason"] == {"image-quarantined": 1}


def test_empty_or_headerless_image_is_corrupt_not_exotic(yolo_ds):
    spec = yolo_ds({"ok": None})
    (Path(spec["images"]) / "empty.jpg").write_bytes(b"")
    (Path(spec["images"]) / "text.png").write_bytes(b"not an image at all")
    m, r = run(spec)
    assert "empty" in expect(r, "image-corrupt", image="images/empty.jpg", quarantined=True).message
    expect(r, "image-corrupt", image="images/text.png", quarantined=True)


def test_truncated_jpeg(yolo_ds):
    spec = yolo_ds({"cut": "0 0.5 0.5 0.2 0.2"})
    p = Path(spec["images"]) / "cut.jpg"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    m, r = run(spec)
    expect(r, "image-truncated", image="images/cut.jpg", quarantined=True)
    assert not m.samples


def test_unsupported_type_and_extension_mismatch(yolo_ds):
    spec = yolo_ds({"ok": None})
    img = Path(spec["images"])
    Image.new("RGB", (20, 20)).save(img / "anim.gif")
    Image.new("RGB", (20, 20)).save(img / "gif-named.jpg", "GIF")
    Image.new("RGB", (20, 20)).save(img / "png-named.jpg", "PNG")
    m, r = run(spec)
    expect(r, "image-unsupported-type", image="images/anim.gif", quarantined=True)
    expect(r, "image-unsupported-type", image="images/gif-named.jpg", quarantined=True)
    expect(r, "image-extension-mismatch", image="images/png-named.jpg", quarantined=False)
    assert set(accepted(m)) == {"images/ok.jpg", "images/png-named.jpg"}


def test_exif_orientation_is_kept_with_a_warning_and_a_tag(yolo_ds):
    spec = yolo_ds({"rot": "0 0.5 0.5 0.2 0.2"})
    p = Path(spec["images"]) / "rot.jpg"
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.new("RGB", (64, 48), "blue").save(p, exif=exif.tobytes())
    m, r = run(spec)
    expect(r, "image-exif-orientation", image="images/rot.jpg", quarantined=False)
    s = accepted(m)["images/rot.jpg"]
    assert "exif-orientation:6" in s.tags and (s.width, s.height) == (64, 48)  # stored pixels, not rotated


def test_duplicate_images_are_both_kept_and_tagged(yolo_ds):
    spec = yolo_ds({"a": "0 0.5 0.5 0.2 0.2", "b": "0 0.4 0.4 0.2 0.2"})
    img = Path(spec["images"])
    (img / "b.jpg").write_bytes((img / "a.jpg").read_bytes())
    m, r = run(spec)
    expect(r, "image-duplicate", image="images/b.jpg")
    s = accepted(m)
    assert len(s) == 2 and "duplicate-of:ds:images/a.jpg" in s["images/b.jpg"].tags
    assert r.counts()["images"]["duplicates"] == 1


def test_background_images_are_counted(yolo_ds):
    m, r = run(yolo_ds({"none": None, "empty": "", "one": "0 0.5 0.5 0.2 0.2"}))
    expect(r, "image-without-annotation", image="images/none.jpg", quarantined=False)
    expect(r, "image-without-boxes", image="images/empty.jpg", quarantined=False)
    assert r.background == 2 and len(m.samples) == 3
    assert accepted(m)["images/none.jpg"].annotation is None
    assert accepted(m)["images/empty.jpg"].annotation == "labels/empty.txt"


def test_a_source_without_any_annotation_file_is_flagged(tmp_path, make_image):
    make_image(tmp_path / "images" / "a.jpg")
    (tmp_path / "labels").mkdir()
    (tmp_path / "labels" / "classes.txt").write_text("drone\n")
    m, r = run({"path": str(tmp_path / "labels"), "format": "yolo", "images": str(tmp_path / "images")})
    expect(r, "source-without-annotations")
    assert r.background == 1


def test_unreadable_image(yolo_ds, tmp_path):
    spec = yolo_ds({"ok": None})
    (tmp_path / "a-folder").mkdir()
    os.symlink(tmp_path / "a-folder", Path(spec["images"]) / "folder.jpg")  # opens, but cannot be read
    m, r = run(spec)
    expect(r, "image-unreadable", image="images/folder.jpg", quarantined=True)


def test_dangling_image_link_is_an_error_not_a_silent_skip(yolo_ds):
    spec = yolo_ds({"ok": None})
    os.symlink("does-not-exist.jpg", Path(spec["images"]) / "dangling.jpg")
    m, r = run(spec)
    f = expect(r, "link-dangling", image="images/dangling.jpg", quarantined=True)
    assert "does-not-exist.jpg" in f.message and r.images_seen == 2 and r.images_accepted == 1


def test_dangling_label_link_quarantines_its_image(yolo_ds):
    spec = yolo_ds({"a": None, "b": "0 0.5 0.5 0.2 0.2"})
    os.symlink("/nowhere/a.txt", Path(spec["path"]) / "a.txt")
    m, r = run(spec)
    expect(r, "link-dangling", image="images/a.jpg", quarantined=True)  # never a silent background image
    assert [s.image for s in m.samples] == ["images/b.jpg"]


def test_unreadable_annotation(yolo_ds, tmp_path):
    spec = yolo_ds({"a": None, "b": "0 0.5 0.5 0.2 0.2"})
    (tmp_path / "dir.txt").mkdir()
    os.symlink(tmp_path / "dir.txt", Path(spec["path"]) / "a.txt")
    m, r = run(spec)
    expect(r, "annotation-unreadable", image="images/a.jpg", quarantined=True)


def test_decoder_warnings_become_findings_and_never_reach_the_terminal(yolo_ds, capfd):
    import cv2
    import numpy as np

    spec = yolo_ds({"a": "0 0.5 0.5 0.2 0.2"})
    img = np.random.default_rng(1).integers(0, 255, (48, 64, 3), np.uint8)
    data = cv2.imencode(".jpg", img)[1].tobytes()
    (Path(spec["images"]) / "a.jpg").write_bytes(data[: len(data) * 2 // 3] + b"\xff\xd9")  # scan data cut
    capfd.readouterr()
    m, r = run(spec)
    f = expect(r, "image-decode-warning", image="images/a.jpg", quarantined=False)
    assert "Corrupt JPEG data" in f.message
    assert "Corrupt JPEG" not in capfd.readouterr().err


def test_voc_size_mismatch(tmp_path, make_image, voc_xml):
    make_image(tmp_path / "a.jpg", 64, 48)
    (tmp_path / "a.xml").write_text(voc_xml("a.jpg", 100, 100))
    m, r = run({"path": str(tmp_path), "format": "voc"})
    expect(r, "size-mismatch", image="a.jpg", element="size", quarantined=True)


@pytest.mark.parametrize("follow", [True, False])
def test_paths_written_in_annotations_never_leave_the_root(tmp_path, make_image, voc_xml, follow):
    outside = make_image(tmp_path / "outside.jpg")
    ds = tmp_path / "ds"
    make_image(ds / "a.jpg")
    (ds / "a.xml").write_text(voc_xml("../outside.jpg"))            # climbs out; the stem finds a.jpg instead
    (ds / "x.xml").write_text(voc_xml("/etc/passwd"))               # absolute
    os.symlink(outside, ds / "link.jpg")                             # a symlink the user made, out of the root
    m, r = run({"path": str(ds), "format": "voc"}, follow_links=follow)
    hits = [f for _, f in r.findings if f.code == "path-escapes-root"]
    assert {f.file for f in hits} == {"a.xml", "x.xml"} | ({"link.jpg"} if not follow else set())
    assert "outside.jpg" not in {s.image for s in m.samples} and "a.jpg" in accepted(m)
    if follow:   # followed, recorded under the name the user gave it
        assert "link.jpg" in accepted(m)
    else:        # the strict rule: --no-follow-links / follow_links: false
        expect(r, "path-escapes-root", image="link.jpg", quarantined=True)


def test_a_symlinked_image_folder_given_by_the_user_is_trusted(tmp_path, make_image):
    make_image(tmp_path / "store" / "a.jpg")
    (tmp_path / "ds" / "labels").mkdir(parents=True)
    (tmp_path / "ds" / "labels" / "classes.txt").write_text("drone\n")
    (tmp_path / "ds" / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (tmp_path / "ds" / "images").symlink_to(tmp_path / "store", target_is_directory=True)
    m, r = run({"path": str(tmp_path / "ds" / "labels"), "images": str(tmp_path / "ds" / "images")})
    assert r.errors == 0 and [s.image for s in m.samples] == ["images/a.jpg"]


# --- annotation files ---------------------------------------------------------------------------------------
def test_annotation_without_image_drops_its_boxes(yolo_ds):
    spec = yolo_ds({"a": "0 0.5 0.5 0.2 0.2"})
    (Path(spec["path"]) / "ghost.txt").write_text("0 0.5 0.5 0.2 0.2\n0 0.1 0.1 0.1 0.1\n")
    m, r = run(spec)
    expect(r, "annotation-without-image")
    assert r.counts()["boxes"] == {"seen": 3, "kept": 1, "dropped": 2, "clipped": 0,
                                   "dropped_by_reason": {"annotation-without-image": 2}}


def test_two_annotations_for_one_image(tmp_path, make_image, voc_xml):
    make_image(tmp_path / "a.jpg")
    (tmp_path / "a.xml").write_text(voc_xml("a.jpg"))
    (tmp_path / "a-copy.xml").write_text(voc_xml("a.jpg", boxes=[("drone", 1, 1, 9, 9)]))
    m, r = run({"path": str(tmp_path), "format": "voc"})
    expect(r, "annotation-conflict", image="a.jpg", quarantined=True)
    assert r.images_seen == 1 and r.boxes_seen == 2 and r.boxes_dropped == 2


@pytest.mark.parametrize("line,code", [
    ("0 0.5 0.5 0.2", "annotation-malformed"),          # field count
    ("0 0.5 0.5 0.2 0.2 0.9", "annotation-malformed"),  # field count
    ("0 a 0.5 0.2 0.2", "annotation-malformed"),        # non-numeric
    ("drone 0.5 0.5 0.2 0.2", "annotation-malformed"),  # class must be an id
    ("0 nan 0.5 0.2 0.2", "annotation-not-finite"),
    ("0 0.5 inf 0.2 0.2", "annotation-not-finite"),
])
def test_malformed_yolo_lines(yolo_ds, line, code):
    m, r = run(yolo_ds({"a": "0 0.5 0.5 0.2 0.2\r\n" + line}))
    expect(r, code, image="images/a.jpg", line=2, quarantined=True)
    assert r.counts()["boxes"]["dropped_by_reason"] == {code: 1, "image-quarantined": 1}


def test_malformed_voc_elements(tmp_path, make_image, voc_xml):
    make_image(tmp_path / "a.jpg")
    make_image(tmp_path / "b.jpg")
    (tmp_path / "a.xml").write_text(voc_xml(boxes=[("drone", 5, 5, "x", 30)]))
    (tmp_path / "b.xml").write_text(voc_xml("b.jpg").replace("<bndbox>", "<bbox>").replace("</bndbox>", "</bbox>"))
    m, r = run({"path": str(tmp_path), "format": "voc"})
    expect(r, "annotation-malformed", image="a.jpg", element="object[0]/bndbox", line=19, quarantined=True)
    expect(r, "annotation-malformed", image="b.jpg", element="object[0]", line=14, quarantined=True)


def test_malformed_xml(tmp_path, make_image, voc_xml):
    make_image(tmp_path / "a.jpg")
    (tmp_path / "a.xml").write_text(voc_xml()[:200])
    m, r = run({"path": str(tmp_path), "format": "voc"})
    expect(r, "xml-malformed", image="a.jpg", quarantined=True)


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
]>
<annotation><filename>&lol3;</filename></annotation>
"""
XXE = """<?xml version="1.0"?>
<!DOCTYPE foo [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>
<annotation><filename>&xxe;</filename></annotation>
"""


@pytest.mark.parametrize("text", [BILLION_LAUGHS, XXE], ids=["billion-laughs", "external-entity"])
def test_dtd_and_entities_are_refused(tmp_path, make_image, text):
    make_image(tmp_path / "a.jpg")
    (tmp_path / "a.xml").write_text(text)
    m, r = run({"path": str(tmp_path), "format": "voc"})
    f = expect(r, "xml-dtd-forbidden", image="a.jpg", line=2, quarantined=True)
    assert "lol" not in f.message and "root:" not in f.message


def test_voc_bad_size_and_flag_are_warnings(tmp_path, make_image, voc_xml):
    make_image(tmp_path / "a.jpg")
    (tmp_path / "a.xml").write_text(voc_xml(difficult="yes").replace("<width>64</width>", "<width>?</width>"))
    m, r = run({"path": str(tmp_path), "format": "voc"})
    expect(r, "voc-bad-size", image="a.jpg", element="size", quarantined=False)
    expect(r, "voc-bad-flag", image="a.jpg", element="difficult", quarantined=False)
    assert len(m.samples[0].boxes) == 1 and not m.samples[0].boxes[0].difficult


def test_malformed_createml(tmp_path, make_image):
    make_image(tmp_path / "a.jpg")
    make_image(tmp_path / "b.jpg")
    (tmp_path / "a.json").write_text(json.dumps([{"image": "a.jpg", "annotations": [{"label": "drone"}]}]))
    (tmp_path / "c.json").write_text(json.dumps({"image": "b.jpg"}))
    m, r = run({"path": str(tmp_path), "format": "createml"})
    expect(r, "createml-malformed", image="a.jpg", element="[0].annotations[0]", quarantined=True)
    assert any(f.code == "createml-malformed" and f.file == "c.json" for _, f in r.findings)


# --- list files ---------------------------------------------------------------------------------------------
def test_darknet_list_resolution(tmp_path, make_image):
    root = tmp_path / "dn"
    make_image(root / "images" / "a.jpg")
    make_image(root / "images" / "b.jpg")
    (root / "labels").mkdir()
    (root / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.2")
    (root / "obj.names").write_text("drone\n")
    (root / "train.txt").write_text("/home/someone/darknet/train/a.jpg\n/home/someone/darknet/train/gone.jpg\n"
                                    "images/b.jpg\n")
    m, r = run({"path": str(root / "train.txt"), "format": "darknet", "images": str(root),
                "classes": str(root / "obj.names")})
    f = expect(r, "layout-info")
    assert "1 of 3" in f.message
    expect(r, "list-entry-unresolved", line=2)
    assert sorted(accepted(m)) == ["images/a.jpg", "images/b.jpg"]
    assert accepted(m)["images/a.jpg"].annotation == "labels/a.txt"
    # labels kept in a folder of their own: the root grows to hold both, paths stay plain relative ones
    (tmp_path / "lab").mkdir()
    (tmp_path / "lab" / "b.txt").write_text("0 0.5 0.5 0.2 0.2")
    m, r = run({"path": str(root / "train.txt"), "format": "darknet", "images": str(root),
                "classes": str(root / "obj.names"), "labels": str(tmp_path / "lab")})
    assert accepted(m)["dn/images/b.jpg"].annotation == "lab/b.txt" and m.sources[0].root == str(tmp_path)


# --- classes ------------------------------------------------------------------------------------------------
def test_classes_file_with_repeated_name(yolo_ds):
    m, r = run(yolo_ds({"a": "1 0.5 0.5 0.2 0.2"}, classes="drone\r\ndrone\r\n"))
    expect(r, "classes-file-invalid", line=2)
    assert m.samples[0].boxes[0].cls == 0


def test_class_id_out_of_range(yolo_ds):
    m, r = run(yolo_ds({"a": "0 0.5 0.5 0.2 0.2\n3 0.5 0.5 0.1 0.1"}, classes="drone\nbird"))
    f = expect(r, "class-id-out-of-range", image="images/a.jpg", line=2, quarantined=True)
    assert "2 names" in f.message


def test_unknown_class_name_and_dropped_class(tmp_path, make_image, voc_xml):
    make_image(tmp_path / "a.jpg")
    make_image(tmp_path / "b.jpg")
    (tmp_path / "a.xml").write_text(voc_xml("a.jpg", boxes=[("Drone", 5, 5, 30, 30), ("bird", 1, 1, 9, 9)]))
    (tmp_path / "b.xml").write_text(voc_xml("b.jpg", boxes=[("Drone", 5, 5, 30, 30), ("kite", 1, 1, 9, 9)]))
    cmap = ClassMap(rename={"Drone": "drone"}, drop=["bird"], classes=["drone"])
    m, r = run({"path": str(tmp_path), "format": "voc"}, class_map=cmap)
    expect(r, "class-dropped", image="a.jpg", element="object[1]", quarantined=False)
    expect(r, "class-unknown", image="b.jpg", element="object[1]", quarantined=True)
    assert m.classes == ["drone"] and [len(s.boxes) for s in m.samples] == [1]
    assert r.counts()["boxes"]["dropped_by_reason"] == {"class-dropped": 1, "class-unknown": 1,
                                                        "image-quarantined": 1}


# --- boxes --------------------------------------------------------------------------------------------------
def test_box_geometry(yolo_ds):
    spec = yolo_ds({
        "zero": "0 0.5 0.5 0.0 0.2",            # zero width
        "neg": "0 0.5 0.5 0.2 -0.1",            # negative height
        "hair": "0 0.9 0.5 0.2 0.2",            # x2 = 1.0 + 0.0; exactly at the edge: fine
        "hair2": "0 0.901 0.5 0.2 0.2",         # x2 = 1.001 (0.064 px on a 64 px side): clipped
        "out": "0 0.95 0.5 0.2 0.2",            # x2 = 1.05 (3.2 px): clearly outside
        "dup": "0 0.5 0.5 0.2 0.2\n0 0.5 0.5 0.2 0.2\n0 0.3 0.3 0.1 0.1",
        "two": "0 0.5 0.5 0.2 0.2\n0 0.5 0.5 0.0 0.1",
    })
    m, r = run(spec)
    expect(r, "box-degenerate", image="images/zero.jpg", line=1, quarantined=True)
    expect(r, "box-degenerate", image="images/neg.jpg", quarantined=True)
    expect(r, "box-clipped", image="images/hair2.jpg", quarantined=False)
    expect(r, "box-outside-image", image="images/out.jpg", quarantined=True)
    expect(r, "box-duplicate", image="images/dup.jpg", line=2, quarantined=False)
    s = accepted(m)
    assert s["images/hair2.jpg"].boxes[0].x2 == 64 and r.boxes_clipped == 1
    assert len(s["images/dup.jpg"].boxes) == 2
    assert not any(f.code == "box-clipped" for _, f in r.findings if f.image == "images/hair.jpg")
    # the good box of an image quarantined for its other box is dropped with that reason
    dropped = [(d.image, d.line, d.reason) for d in r.dropped if d.image == "images/two.jpg"]
    assert dropped == [("images/two.jpg", 1, "image-quarantined"), ("images/two.jpg", 2, "box-degenerate")]


def test_pixel_values_in_a_yolo_file_get_a_fix_that_says_so(yolo_ds):
    m, r = run(yolo_ds({"px": "0 32 24 10 10"}))
    f = expect(r, "box-outside-image", image="images/px.jpg", quarantined=True)
    assert "look like pixels" in f.fix


def test_image_quarantined_is_the_reason_for_the_other_boxes(yolo_ds):
    m, r = run(yolo_ds({"two": "0 0.5 0.5 0.2 0.2\n0 1.5 0.5 0.2 0.2"}))
    assert [d.reason for d in r.dropped] == ["image-quarantined", "box-outside-image"]
    expect(r, "box-outside-image", image="images/two.jpg", line=2, quarantined=True)
    assert r.counts()["boxes"]["dropped_by_reason"] == {"box-outside-image": 1, "image-quarantined": 1}


# --- manifests checked against their files ------------------------------------------------------------------
def test_validate_manifest_finds_missing_and_changed_images(yolo_ds, make_image):
    spec = yolo_ds({"a": "0 0.5 0.5 0.2 0.2", "b": "0 0.5 0.5 0.2 0.2", "c": None})
    m, r = run(spec)
    assert not validate(m, progress=False).errors
    img = Path(spec["images"])
    (img / "a.jpg").unlink()
    make_image(img / "b.jpg", 64, 48)  # new pixels, same name
    r2 = validate(m, progress=False)
    expect(r2, "image-missing", image="images/a.jpg", quarantined=True)
    expect(r2, "image-changed", image="images/b.jpg", quarantined=True)
    assert r2.balanced and r2.images_accepted == 1


def test_every_code_has_a_test():
    source = Path(__file__).read_text()
    tested = (set(re.findall(r'expect\(\w+, "([a-z-]+)"', source))          # expect(report, "code", ...)
              | set(re.findall(r'\("[^"]*", "([a-z-]+)"\),', source))     # parametrize (line, "code")
              | set(re.findall(r'"([a-z-]+)": 1[,}]', source)))           # dropped_by_reason == {"code": 1}
    assert set(CODES) - tested == set()
