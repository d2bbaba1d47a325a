"""Per-image checks: stays inside the root, real type by content, not truncated, decodes, EXIF orientation, sha256.

Runs in a thread pool: reading, hashing and header parsing release the GIL and run in parallel; the pixel decode
goes through the one image reader (dsops.core.image), which captures the native decoder's messages.
"""
from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass, field
from pathlib import Path

from dsops.core import image
from dsops.formats.base import dangling, inside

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


def check(path: Path, roots: Path | tuple[Path, ...], *, decode: bool = True, follow_links: bool = True
          ) -> ImageInfo:
    """``roots``: the folders the image may lie in (the dataset root and the image folder as given).
    ``follow_links``: a symlink placed there is read wherever it points (symlink farms, DVC's symlink cache);
    False is the strict rule: an image whose link resolves outside every root is refused (path-escapes-root)."""
    info = ImageInfo()
    roots = (roots,) if isinstance(roots, Path) else roots
    target = dangling(path)
    if target is not None:
        info.problems.append(("link-dangling", f"the image is a symbolic link to {target}, which does not exist"))
        return info
    if not any(inside(r, path, follow_links=follow_links) for r in roots):
        strict = "" if follow_links else " (--no-follow-links: symlinks out of the root are refused)"
        info.problems.append(("path-escapes-root", f"the image resolves to {os.path.realpath(path)}, outside the "
                              f"dataset root {roots[0]}{strict}; it is not read"))
        return info
    try:
        data = image.read_bytes(path)
    except image.ImageError as e:
        info.problems.append((e.code, e.message))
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
        out = image.decode(data, "bgr")  # the one reader and its EXIF policy (stored pixels)
        arr = out.pixels
        if arr is None:
            info.problems.append(("image-corrupt", "the pixel data does not decode" +
                                  (f" ({'; '.join(out.warnings)})" if out.warnings else "")))
            return info
        for w in out.warnings:
            info.problems.append(("image-decode-warning", f"the decoder reports: {w}"))
        h, w = arr.shape[:2]
        if (w, h) != (info.width, info.height):
            info.problems.append(("image-corrupt", f"decodes to {w}x{h} but the header says "
                                  f"{info.width}x{info.height}"))
            return info
    if info.orientation != 1:
        info.problems.append(("image-exif-orientation", f"EXIF orientation is {info.orientation}"))
    return info
