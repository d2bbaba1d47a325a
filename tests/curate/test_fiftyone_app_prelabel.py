"""Browser test: `dsops view` of a re-ingested pre-labelled folder opens the App on the review queue (the saved view
prelabel-review: the unreviewed images only). Headless Chromium as in test_fiftyone_app.py."""
from __future__ import annotations

import base64
import os
import subprocess
import sys
import time
import uuid

import pytest

from dsops.curate import fiftyone_db
from tests.curate.test_fiftyone_app import CHROMIUM, COUNT_JS, LOADED_JS, ROOT, Chromium, _free_port, stop_view
from tests.prelabel.test_prelabel import FakeBackend, _images, labelimg_save

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not os.access(CHROMIUM, os.X_OK),
                       reason="needs Debian's chromium (apt-get install -y chromium) for the App browser test"),
]


def test_app_opens_on_the_unreviewed_images(tmp_path):
    from dsops.cli import main
    from dsops.ingest import SourceSpec, ingest
    from dsops.prelabel import prelabel

    imgs = _images(tmp_path / "frames")
    (tmp_path / "m.onnx").write_bytes(b"x")
    prelabel(tmp_path / "frames", tmp_path / "m.onnx", "voc", tmp_path / "frames", backend=FakeBackend())
    m0, _ = ingest([SourceSpec(str(tmp_path / "frames"), "voc")], name="loop", progress=False)
    b = next(s for s in m0.samples if s.image == "b.png")
    labelimg_save("voc", tmp_path / "frames" / "b.xml", imgs["b"], b.boxes, m0.classes, verified=True)
    manifest = tmp_path / "loop.jsonl"
    assert main(["ingest", str(tmp_path / "frames"), "-o", str(manifest)]) == 0
    fiftyone_db.connect()
    name, port = f"dsops-test-app-{uuid.uuid4().hex[:8]}", _free_port()
    view = subprocess.Popen([sys.executable, "-m", "dsops.cli", "view", str(manifest), "--dataset", name,
                             "--port", str(port)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    browser = None
    try:
        log, url = [], None
        for line in view.stdout:
            log.append(line)
            if line.startswith("App: "):
                url = line.split()[1]
                break
        else:
            pytest.fail("dsops view exited before serving the App:\n" + "".join(log))
        assert url.endswith("?view=prelabel-review") and any("4 pre-labelled images nobody reviewed" in x for x in log)
        browser = Chromium(tmp_path / "chromium-profile")
        browser.call("Page.navigate", session=True, url=url)
        deadline, shown, count = time.monotonic() + 90, 0, None
        while time.monotonic() < deadline and (shown < 4 or count != "4 samples"):
            time.sleep(0.5)
            shown, count = browser.evaluate(LOADED_JS) or 0, browser.evaluate(COUNT_JS)
        png = base64.b64decode(browser.call("Page.captureScreenshot", session=True, format="png")["data"])
        (tmp_path / "app.png").write_bytes(png)
        assert count == "4 samples", f"the App says {count!r} (screenshot: {tmp_path / 'app.png'})"
    finally:
        if browser is not None:
            browser.close()
        stop_view(view, name)
