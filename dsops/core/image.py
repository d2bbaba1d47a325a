"""The one image reader: a file (or its bytes) -> pixels, with one EXIF policy, and every problem as a typed error.

Every place that decodes an image for the model goes through here: ingest's checks, the training loader,
evaluation, export calibration, detect / track / range, FiftyOne predictions, dedupe, the board-side RKNN runner.

EXIF policy: the pixels are returned **as stored**; the EXIF orientation tag is ignored. Boxes are drawn on the
stored pixels (LabelImg shows images unrotated and writes its coordinates against them), ingest checks boxes
against them and tags such images ``exif-orientation:N``, so training, evaluation and deployment must all see the
same frame. (``cv2.IMREAD_COLOR`` alone would rotate a phone photo in one place and not in another.)

Problems never leak to the terminal: the file is read by Python (so OpenCV's "can't open/read file" warning never
fires; a missing file, a dangling link and an unreadable one are told apart), OpenCV's log is silenced, and what
libjpeg / libpng print on stderr while decoding (``Corrupt JPEG data: ...``) is captured and handed back as
``Decoded.warnings``, which ingest turns into ``image-decode-warning`` findings.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from dsops.core.errors import DataError

cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)

MODES = ("rgb", "bgr", "gray")
_FLAGS = {
    ("bgr", 1): cv2.IMREAD_COLOR, ("bgr", 2): cv2.IMREAD_REDUCED_COLOR_2, ("bgr", 4): cv2.IMREAD_REDUCED_COLOR_4,
    ("bgr", 8): cv2.IMREAD_REDUCED_COLOR_8, ("gray", 1): cv2.IMREAD_GRAYSCALE,
    ("gray", 2): cv2.IMREAD_REDUCED_GRAYSCALE_2, ("gray", 4): cv2.IMREAD_REDUCED_GRAYSCALE_4,
    ("gray", 8): cv2.IMREAD_REDUCED_GRAYSCALE_8,
}


class ImageError(DataError):
    """An image that cannot be turned into pixels. ``code`` is the validation code it maps to."""

    def __init__(self, code: str, message: str, *, file: str, fix: str):
        self.code = code
        super().__init__(message, file=file, fix=fix)


@dataclass
class Decoded:
    pixels: np.ndarray | None                         # None: the data does not decode
    warnings: list[str] = field(default_factory=list)  # what the native decoder printed (libjpeg, libpng)


def flags(mode: str = "rgb", reduce: int = 1) -> int:
    """The cv2 decode flags for ``mode`` at 1/``reduce`` scale (2/4/8: libjpeg's DCT scaling), EXIF ignored."""
    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {MODES}")
    key = ("gray" if mode == "gray" else "bgr", int(reduce))
    if key not in _FLAGS:
        raise ValueError(f"reduce must be 1, 2, 4 or 8, got {reduce}")
    return _FLAGS[key] | cv2.IMREAD_IGNORE_ORIENTATION


def read_bytes(path: str | os.PathLike) -> bytes:
    """The file's bytes, or an ImageError saying whether it is missing, a dangling link or unreadable."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        if os.path.islink(path):
            raise ImageError("link-dangling", f"symbolic link to {os.readlink(path)}, which does not exist",
                             file=str(path), fix="restore the link's target (`ls -l` shows it; DVC: `dvc checkout`)"
                             ) from None
        raise ImageError("image-missing", "the image file does not exist", file=str(path),
                         fix="restore the file, or point the manifest at where the data now is: "
                             "`dsops manifest relocate MANIFEST --root SOURCE=DIR`") from None
    except OSError as e:
        raise ImageError("image-unreadable", f"cannot read the image: {e.strerror or e}", file=str(path),
                         fix="check the file's permissions") from None


def decode(data: bytes, mode: str = "rgb", reduce: int = 1) -> Decoded:
    """Decode bytes (JPEG, PNG, BMP) with the EXIF policy above; native decoder messages are captured."""
    f = flags(mode, reduce)
    buf = np.frombuffer(data, np.uint8)
    with _native_stderr() as messages:
        img = cv2.imdecode(buf, f) if buf.size else None
    if img is not None and mode == "rgb":
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return Decoded(img, messages)


def read_image(path: str | os.PathLike, mode: str = "rgb", reduce: int = 1) -> np.ndarray:
    """``path`` -> (H, W, 3) uint8 RGB (or BGR, or (H, W) gray), stored orientation; ImageError when it cannot."""
    out = decode(read_bytes(path), mode, reduce)
    if out.pixels is None:
        raise ImageError("image-corrupt", "the image data does not decode" +
                         (f" ({'; '.join(out.warnings)})" if out.warnings else ""), file=str(path),
                         fix="run `dsops validate` on the manifest; re-export or re-download the image")
    return out.pixels


# --- native stderr capture ------------------------------------------------------------------------------------
_lock = threading.Lock()
_capture: list = []          # [temp file] once opened, per process
_saved: list[int] = []       # the real stderr while a capture runs (so a fork in between can restore it)


@contextlib.contextmanager
def _native_stderr():
    """Route file descriptor 2 into a temp file while one decode runs; yield the lines it received.

    The descriptor is process-wide, so decodes that capture run one at a time (only the decode call itself;
    reading, hashing and header parsing stay parallel); loader worker processes each hold their own. What another
    thread writes to stderr in that millisecond is captured too: progress-bar redraws (they carry a carriage
    return) are handed on to the real stderr, anything else would be reported with the decoder's messages.
    """
    messages: list[str] = []
    with _lock:
        if not _capture:
            _capture.append(tempfile.TemporaryFile())
        tmp = _capture[0]
        try:
            saved = os.dup(2)
        except OSError:  # no stderr at all: nothing to capture
            yield messages
            return
        tmp.seek(0)
        tmp.truncate()
        _saved.append(saved)
        os.dup2(tmp.fileno(), 2)
        try:
            yield messages
        finally:
            os.dup2(saved, 2)
            _saved.clear()
            tmp.seek(0)
            data = tmp.read()
            parts = data.split(b"\n")
            for k, line in enumerate(parts):
                if b"\r" in line:  # a progress bar another thread drew meanwhile: not the decoder's; hand it on
                    os.write(saved, line + (b"\n" if k < len(parts) - 1 else b""))
                elif line.strip():
                    messages.append(line.decode("utf-8", "replace").strip())
            os.close(saved)


def _after_fork_in_child() -> None:
    """A child forked while another thread captured (a loader worker) gets its real stderr back, a free lock and
    a capture file of its own."""
    global _lock
    if _saved:
        os.dup2(_saved[0], 2)
        _saved.clear()
    _lock = threading.Lock()
    _capture.clear()


os.register_at_fork(after_in_child=_after_fork_in_child)
