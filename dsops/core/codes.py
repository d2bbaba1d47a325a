"""Every validation code dsops files, in one place: severity, what it means, and the default fix; and the one way
a finding is filed (``Reporter``, ``finding``), so every reader (formats, ingest, validate) reports through it.

Codes are stable (tests, reports and users' scripts key on them). An ERROR quarantines the image it names (all
its boxes are dropped with the code as the reason); a WARNING keeps the image (possibly repaired, e.g. a clipped
box); INFO is counted and changes nothing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from dsops.core.findings import Finding, Severity

E, W, I = Severity.ERROR, Severity.WARNING, Severity.INFO

# A box corner may stick out of the image by this fraction of the image side (or by HAIR_PX pixels, whichever is
# larger) and is clipped with a warning; further out it is an error. DroneNet's worst edge box is 0.26 % out.
HAIR_FRACTION = 0.005
HAIR_PX = 1.0


@dataclass(frozen=True)
class Code:
    severity: Severity
    meaning: str
    fix: str


CODES: dict[str, Code] = {
    # images
    "image-corrupt": Code(E, "the image file does not decode", "re-export or re-download the image"),
    "image-truncated": Code(E, "the image file ends early (no JPEG EOI / PNG IEND marker)",
                            "re-copy the file; a truncated download decodes to a grey band"),
    "image-unsupported-type": Code(E, "not a JPEG, PNG or BMP image (by content or extension)",
                                   "convert it to JPEG or PNG"),
    "image-extension-mismatch": Code(W, "the file's content type differs from its extension",
                                     "rename it to the extension of its real type"),
    "image-exif-orientation": Code(W, "EXIF orientation is not 1; boxes are taken as drawn on the stored pixels "
                                      "(LabelImg shows them unrotated), loaders must ignore the EXIF rotation",
                                   "bake the rotation into the pixels and re-check the boxes; every dsops reader "
                                   "(dsops.core.image) ignores the tag, so train and deploy see the same frame"),
    "image-duplicate": Code(W, "byte-identical to another image (same sha256); both kept and tagged "
                               "duplicate-of:<key>", "remove one copy, or let `dsops split` keep them together"),
    "image-decode-warning": Code(W, "the image decodes, but the decoder reported damage (e.g. libjpeg's 'Corrupt "
                                    "JPEG data: premature end of data segment'): part of it may be grey",
                                 "look at the image; re-export or re-download it if it shows a grey band"),
    "image-without-annotation": Code(I, "no annotation file: kept as a background image", ""),
    "image-without-boxes": Code(I, "an annotation file with no boxes: kept as a background image", ""),
    "image-unreadable": Code(E, "the image cannot be opened (permissions, a broken link)", "check the file"),
    "image-missing": Code(E, "a manifest sample's image file is gone", "restore the file or re-run ingest"),
    "image-changed": Code(E, "the image bytes differ from the manifest's sha256 (or its size changed)",
                          "re-run ingest so the manifest describes the files as they are"),
    "size-mismatch": Code(E, "the annotation's declared image size differs from the real image",
                          "re-save the annotation against this image (the boxes may belong to another size)"),
    "path-escapes-root": Code(E, "a path written in an annotation or list file leaves the dataset root (absolute, "
                                 "'..'), or, with --no-follow-links, a symlink points out of it; not followed",
                              "refer to images by a relative name inside the dataset folder (a symlink you place "
                              "there is followed unless --no-follow-links / follow_links: false)"),
    "link-dangling": Code(E, "a symbolic link (image or annotation) whose target does not exist; the image it "
                             "stands for is quarantined, never skipped silently",
                          "restore the target or re-create the link (`ls -l` shows where it points; in a DVC "
                          "repository `dvc checkout` restores the cache links)"),
    # annotation files
    "annotation-without-image": Code(E, "an annotation file whose image is not found; its boxes are dropped",
                                     "add the image, or delete the stale annotation"),
    "annotation-conflict": Code(E, "a second annotation file claims an image that already has one",
                                "keep one annotation file per image"),
    "annotation-malformed": Code(E, "a line or element cannot be read (field count, non-numeric, missing element)",
                                 "fix the line to `class cx cy w h` (YOLO) or the element (VOC/CreateML)"),
    "annotation-not-finite": Code(E, "a coordinate is NaN or infinite", "re-export the annotation"),
    "annotation-unreadable": Code(E, "an annotation file cannot be opened (permissions, I/O error)",
                                  "check the file's permissions"),
    "xml-malformed": Code(E, "the XML file is not well-formed", "re-save it from the annotation tool"),
    "xml-dtd-forbidden": Code(E, "the XML declares a DTD or entities (billion laughs, external entities); "
                                 "refused, never expanded", "remove the DOCTYPE/ENTITY declarations"),
    "voc-bad-size": Code(W, "<size> is missing numbers; the real image size is used", ""),
    "voc-bad-flag": Code(W, "<difficult>/<truncated> is not 0 or 1; read as 0", "write 0 or 1"),
    "createml-malformed": Code(E, "the CreateML JSON does not have the expected structure",
                               "a list of {image, annotations: [{label, coordinates: {x, y, width, height}}]}"),
    "source-without-annotations": Code(W, "a source with images but not one annotation file: every image is "
                                          "counted as background", "check that the path points at the annotation "
                                          "folder (and --images at the images)"),
    "layout-info": Code(I, "how the layout was interpreted (e.g. a foreign absolute path resolved by name)", ""),
    "list-entry-unresolved": Code(E, "a list-file entry names an image that is not under the given root",
                                  "pass the folder that holds the images as the root, or fix the list"),
    # classes
    "classes-file-invalid": Code(W, "the classes file has an empty or repeated name",
                                 "one unique class name per line, id 0 first"),
    "class-id-out-of-range": Code(E, "a class id has no name in the classes file (LabelImg rewrote classes.txt?)",
                                  "restore the classes.txt the labels were written with, or fix the ids"),
    "class-unknown": Code(E, "a class name is not in the class list or class map",
                          "add it to the class map (rename/merge) or drop it there explicitly"),
    "class-dropped": Code(I, "the class map drops this class; the box is removed", ""),
    # boxes
    "box-degenerate": Code(E, "zero or negative width or height", "redraw the box"),
    "box-clipped": Code(W, "the box sticks out of the image by a hair (within tolerance) and was clipped", ""),
    "box-outside-image": Code(E, "the box lies clearly outside the image", "redraw the box inside the image"),
    "box-duplicate": Code(W, "an identical box (same class and corners) appears twice; the copy is dropped",
                          "delete the repeated box"),
    # the image is quarantined because of another finding: the reason its other boxes were dropped
    "image-quarantined": Code(E, "the box was dropped because its image is quarantined", ""),
}


def severity(code: str) -> Severity:
    return CODES[code].severity


def finding(code: str, file: str, message: str, *, fix: str | None = None, line: int | None = None,
            element: str | None = None, image: str | None = None) -> Finding:
    """The Finding of ``code``: its severity and (unless ``fix`` is given) its default fix come from CODES."""
    try:
        c = CODES[code]
    except KeyError:
        raise KeyError(f"unknown finding code {code!r}: add it to CODES in dsops/core/codes.py") from None
    return Finding(code, c.severity, file, message, c.fix if fix is None else fix, line, element, image)


class Reporter:
    """What a reader is handed to report problems: ``reporter(code, file, message, line=, element=, image=, fix=)``.

    Each finding goes to ``emit`` (default: ``self.findings``); ``errors`` maps every image an ERROR finding names to
    its codes, which is what quarantines the image."""

    def __init__(self, emit: Callable[[Finding], None] | None = None):
        self.findings: list[Finding] = []
        self.emit = emit if emit is not None else self.findings.append
        self.errors: dict[str, set[str]] = {}

    def __call__(self, code: str, file: str, message: str, *, line: int | None = None, element: str | None = None,
                 image: str | None = None, fix: str | None = None) -> Finding:
        f = finding(code, file, message, fix=fix, line=line, element=element, image=image)
        self.emit(f)
        if image is not None and f.severity == Severity.ERROR:
            self.errors.setdefault(image, set()).add(code)
        return f
