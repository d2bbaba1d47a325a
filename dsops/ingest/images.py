"""Per-image checks: stays inside the root, real type by content, not truncated, decodes, EXIF orientation, sha256.

Runs in a thread pool: hashing and cv2.imdecode release the GIL, so two cores decode two images at once.
"""
from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass, field
from pathlib import Path

from dsops.formats.base import inside

ACCEPTED = {"jpeg", "png", "bmp"}
_EXT_KIND = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png", ".bmp": "bmp", ".gif": "gif", ".tif": "tiff",
             ".tiff": "tiff", ".webp": "webp", ".heic": "heif", ".heif": "heif", ".avif": "heif"}


@dataclass
class ImageInfo:
    sha256: str | None = None
    width: int | None = None
    height: int | None = None
    orientation: int = 1
    # (code, message) pairs; the caller turns them into findings for this image
    problems: list[tuple[str, str]] = field(default_factory=list)


def sniff(head: bytes) -> str | None:
    if head.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head.startswith(b"BM"):
        return "bmp"
    if head.startswith((b"GIF87a", b"GIF89a")):
        return "gif"
    if head.startswith((b"II*\x00", b"MM\x00*")):
        return "tiff"
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "webp"
    if head[4:8] == b"ftyp":
        return "heif"
    return None


def truncated(kind: str, data: bytes) -> bool:
    if kind == "jpeg":
        # Entropy-coded data never holds FF D9, so the image's EOI must follow the last start-of-scan marker;
        # bytes after the EOI (camera trailers) are allowed.
        eoi, sos = data.rfind(b"\xff\xd9"), data.rfind(b"\xff\xda")
        return eoi < 0 or eoi < sos
    if kind == "png":
        return data.rfind(b"IEND") < 0
    return False


def check(path: Path, roots: Path | tuple[Path, ...], *, decode: bool = True) -> ImageInfo:
    """``roots``: the folders the image may resolve into (the dataset root and the image folder as given, so a
    symlinked image folder is fine while a symlink inside it that points elsewhere is not)."""
    info = ImageInfo()
    roots = (roots,) if isinstance(roots, Path) else roots
    if not any(inside(r, path) for r in roots):
        info.problems.append(("path-escapes-root", f"the image resolves to {os.path.realpath(path)}, outside the "
                              f"dataset root {roots[0]}; it is not read"))
        return info
    try:
        data = path.read_bytes()
    except OSError as e:
        info.problems.append(("image-unreadable", f"cannot read the image: {e.strerror or e}"))
        return info
    info.sha256 = hashlib.sha256(data).hexdigest()
    kind = sniff(data[:16])
    ext_kind = _EXT_KIND.get(path.suffix.lower())
    if kind is None and ext_kind in ACCEPTED:
        # named like a JPEG/PNG/BMP but with no such header: a broken file, not an exotic format
        what = "the file is empty" if not data else f"the first bytes {data[:8].hex(' ')} are no image header"
        info.problems.append(("image-corrupt", f"{what} ({len(data)} bytes)"))
        return info
    if kind not in ACCEPTED:
        what = kind.upper() if kind else "unrecognised content"
        info.problems.append(("image-unsupported-type", f"{what} ({path.suffix or 'no extension'}); dsops reads "
                              "JPEG, PNG and BMP"))
        return info
    if ext_kind != kind:
        info.problems.append(("image-extension-mismatch", f"the content is {kind.upper()} but the extension is "
                              f"{path.suffix!r}"))
    if truncated(kind, data):
        info.problems.append(("image-truncated", f"the {kind.upper()} data ends before its end marker "
                              f"({len(data)} bytes)"))
        return info
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            info.width, info.height = im.size
            info.orientation = int(im.getexif().get(0x0112, 1) or 1)
    except Image.DecompressionBombError as e:
        info.problems.append(("image-corrupt", f"refused as a decompression bomb: {e}"))
        return info
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        info.problems.append(("image-corrupt", f"the header does not parse: {e}"))
        return info
    if decode:
        import cv2
        import numpy as np

        arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        if arr is None:
            info.problems.append(("image-corrupt", "the pixel data does not decode"))
            return info
        h, w = arr.shape[:2]
        if (w, h) != (info.width, info.height):
            info.problems.append(("image-corrupt", f"decodes to {w}x{h} but the header says "
                                  f"{info.width}x{info.height}"))
            return info
    if info.orientation != 1:
        info.problems.append(("image-exif-orientation", f"EXIF orientation is {info.orientation}"))
    return info
