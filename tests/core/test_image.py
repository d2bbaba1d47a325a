"""The one image reader: one EXIF policy from training to deployment, typed errors, no native noise on stderr."""
import os

import cv2
import numpy as np
import pytest
from PIL import Image

from dsops.core.image import ImageError, decode, read_image
from dsops.inference import Backend


@pytest.fixture
def rotated_jpeg(tmp_path):
    """A 320x160 JPEG whose EXIF says "rotate 90 CW to display": left half white in the stored pixels."""
    pixels = np.zeros((160, 320, 3), np.uint8)
    pixels[:, :160] = 255
    pixels[:20, :, 0] = 200  # a red-ish top band, so a flip would show too
    exif = Image.Exif()
    exif[0x0112] = 6
    path = tmp_path / "phone.jpg"
    Image.fromarray(pixels).save(path, exif=exif, quality=95)
    return path


class RecordingBackend(Backend):
    """Stands in for a network in `dsops detect`: the shared Backend preprocessing, then records its input."""

    kind, names, imgsz = "recording", ["drone"], (320, 320)

    def __init__(self):
        self.seen = []

    def raw(self, img_lb):
        self.seen.append(img_lb.copy())
        return np.zeros((1, 5, 0), np.float32)


def test_an_exif_rotated_jpeg_gives_the_same_tensor_in_training_and_in_detect(rotated_jpeg):
    import torch

    from dsops.data.dataset import DetectionDataset
    from dsops.deploy.detect import DetectConfig, detect_stream, open_source
    from dsops.ingest import SourceSpec, ingest

    (rotated_jpeg.parent / "classes.txt").write_text("drone\n")
    (rotated_jpeg.parent / "phone.txt").write_text("0 0.25 0.5 0.2 0.4\n")
    m, r = ingest([SourceSpec(str(rotated_jpeg.parent), "yolo")], name="exif", progress=False)
    assert r.count("image-exif-orientation") == 1 and m.samples[0].tags == ("exif-orientation:6",)
    assert (m.samples[0].width, m.samples[0].height) == (320, 160)  # stored size, as the boxes were drawn on it

    train_x, _, _ = DetectionDataset(m, m.samples, 320)[0]            # (3, 320, 320) uint8, what training sees

    backend = RecordingBackend()
    src = open_source(rotated_jpeg)                                     # what `dsops detect IMG` reads
    list(detect_stream(src.frames, backend, DetectConfig(track=False)))
    detect_x = torch.from_numpy(np.ascontiguousarray(backend.seen[0].transpose(2, 0, 1)))
    assert detect_x.shape == train_x.shape == (3, 320, 320)
    assert torch.equal(detect_x, train_x)
    assert detect_x[:, 80:240, :150].float().mean() > 200  # upright as stored: the white half is on the left


def test_every_mode_ignores_the_exif_tag(rotated_jpeg):
    rgb, bgr, gray = (read_image(rotated_jpeg, m) for m in ("rgb", "bgr", "gray"))
    assert rgb.shape == bgr.shape == (160, 320, 3) and gray.shape == (160, 320)
    assert np.array_equal(rgb, bgr[..., ::-1]) and rgb[:, :150].mean() > 200 and gray[40:, 170:].mean() < 30
    assert read_image(rotated_jpeg, "gray", 4).shape == (40, 80)  # DCT-scaled decode


def test_missing_dangling_and_corrupt_files_are_told_apart(tmp_path):
    with pytest.raises(ImageError) as e:
        read_image(tmp_path / "gone.jpg")
    assert e.value.code == "image-missing" and "relocate" in e.value.fix
    os.symlink(tmp_path / "nowhere.jpg", tmp_path / "link.jpg")
    with pytest.raises(ImageError) as e:
        read_image(tmp_path / "link.jpg")
    assert e.value.code == "link-dangling" and "nowhere.jpg" in e.value.message
    (tmp_path / "bad.jpg").write_bytes(b"\xff\xd8\xff\xe0garbage")
    with pytest.raises(ImageError) as e:
        read_image(tmp_path / "bad.jpg")
    assert e.value.code == "image-corrupt"


def test_native_decoder_messages_are_captured_not_printed(capfd):
    img = np.random.default_rng(0).integers(0, 255, (64, 64, 3), np.uint8)
    data = cv2.imencode(".jpg", img)[1].tobytes()
    capfd.readouterr()
    out = decode(data[: len(data) // 2] + b"\xff\xd9")
    assert out.pixels is not None and any("Corrupt JPEG data" in w for w in out.warnings)
    assert decode(data).warnings == []
    captured = capfd.readouterr()
    assert "Corrupt JPEG" not in captured.err and "WARN" not in captured.err


def test_a_fork_during_a_capture_leaves_the_child_a_working_reader():
    """A loader worker forked while another thread decodes must not inherit a held lock or a redirected stderr."""
    import dsops.core.image as image

    data = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    with image._native_stderr():
        capture = os.fstat(image._capture[0].fileno()).st_ino
        assert os.fstat(2).st_ino == capture  # the parent's stderr is the capture file right now
        pid = os.fork()
        if pid == 0:  # the child: decodes (no deadlock) and its fd 2 is the real stderr again, not the temp file
            ok = image.decode(data).pixels is not None and os.fstat(2).st_ino != capture
            os._exit(0 if ok else 3)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
