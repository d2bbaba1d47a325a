"""Browser test: `dsops view` serves the FiftyOne App on localhost and headless Chromium shows every sample.

Drives Debian's /usr/bin/chromium over the DevTools protocol on a pipe (--remote-debugging-pipe: JSON messages ending
in NUL on fds 3 and 4), so no websocket client or browser download is needed. Records every request the page makes.
"""
from __future__ import annotations

import base64
import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from urllib.parse import urlparse

import pytest

from dsops.core import Manifest
from dsops.curate import fiftyone_db

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parents[2]
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
                  "--disable-extensions", "--window-size=1280,1200"]
LOADED_JS = "document.querySelectorAll('[data-cy=looker] canvas[canvas-loaded=true]').length"  # drawn thumbnails
COUNT_JS = "document.querySelector('[data-cy=entry-counts]')?.textContent"                      # "24 samples"
APPLY_JS = ("Array.from(document.querySelectorAll('[data-cy=popout] *'))"                         # the tagger's
            ".find(e => e.children.length === 0 && e.textContent === 'Apply')")                     # Apply button

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not os.access(CHROMIUM, os.X_OK),
                       reason="needs Debian's chromium (apt-get install -y chromium) for the App browser test"),
]


class Chromium:
    """A headless Chromium and one page, over the DevTools protocol on a pipe."""

    def __init__(self, profile: Path):
        to_r, to_w = os.pipe()
        from_r, from_w = os.pipe()
        # fds >= 10 so the shell's `3<&R 4>&W` cannot clobber one with the other
        r, w = fcntl.fcntl(to_r, fcntl.F_DUPFD, 10), fcntl.fcntl(from_w, fcntl.F_DUPFD, 10)
        os.close(to_r), os.close(from_w)
        self.proc = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{r} 4>&{w} {r}<&- {w}>&-', CHROMIUM, *CHROMIUM_FLAGS,
             "--remote-debugging-pipe", f"--user-data-dir={profile}", "about:blank"],
            pass_fds=(r, w), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(r), os.close(w)
        self.tx, self.rx = os.fdopen(to_w, "wb", buffering=0), os.fdopen(from_r, "rb", buffering=0)
        self.buf, self.next_id, self.events = b"", 0, []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]

    def call(self, method: str, session: bool = False, **params) -> dict:
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.tx.write(json.dumps(msg).encode() + b"\0")
        while True:
            reply = self._read()
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            if "method" in reply:
                self.events.append(reply)

    def _read(self) -> dict:
        while b"\0" not in self.buf:
            chunk = self.rx.read(1 << 16)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def evaluate(self, expression: str):
        return self.call("Runtime.evaluate", session=True, expression=expression, returnByValue=True)["result"].get(
            "value")

    def wait_for(self, expression: str, expected, timeout: float = 30) -> None:
        deadline, value = time.monotonic() + timeout, None
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value == expected:
                return
            time.sleep(0.25)
        raise AssertionError(f"{expression} is {value!r}, not {expected!r}, after {timeout} s")

    def press_enter(self) -> None:
        self.call("Input.dispatchKeyEvent", session=True, type="keyDown", key="Enter", code="Enter",
                  windowsVirtualKeyCode=13, text="\r")
        self.call("Input.dispatchKeyEvent", session=True, type="keyUp", key="Enter", code="Enter",
                  windowsVirtualKeyCode=13)

    def requested_urls(self) -> list[str]:
        return [e["params"]["request"]["url"] for e in self.events if e["method"] == "Network.requestWillBeSent"]

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except RuntimeError:  # the browser may close the pipe before it answers
            pass
        self.proc.wait(timeout=30)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_view(view: subprocess.Popen, dataset: str) -> None:
    """End `dsops view` with Ctrl+C, as a user does (it must exit 0), and delete its test dataset."""
    import fiftyone as fo

    view.send_signal(signal.SIGINT)
    try:
        # communicate, not wait: the test stopped reading at "App: ", and the server's request log since then can
        # fill the pipe, where the view would block on its next write and never exit
        try:
            out, _ = view.communicate(timeout=30)  # the shutdown gives up after 5 s (dsops.commands.view.shutdown)
        except subprocess.TimeoutExpired:
            view.kill()
            out, _ = view.communicate()
            raise AssertionError("dsops view did not exit within 30 s of Ctrl+C; its output:\n" + out[-6000:])
        assert view.returncode == 0, out[-4000:]
    finally:
        view.kill() if view.poll() is None else None
        if fo.dataset_exists(dataset):
            fo.delete_dataset(dataset)


def test_app_shows_every_sample_stays_local_and_its_tags_come_back(tmp_path, synth_dataset):
    """The user's path: `dsops ingest` the synthetic LabelImg set, `dsops view` it, look at it in a browser, tag a
    sample `exclude` in the App, `dsops tags pull --drop-excluded`."""
    import fiftyone as fo

    from dsops.cli import main

    fiftyone_db.connect()  # this process owns the database; `dsops view` attaches to it
    manifest, report = tmp_path / "m.jsonl", tmp_path / "report.json"
    assert main(["ingest", str(synth_dataset / "annotations"), "--format", "voc", "--images",
                 str(synth_dataset / "images"), "-o", str(manifest), "--report", str(report)]) == 0
    n, name, port = len(Manifest.read(manifest)), f"dsops-test-app-{uuid.uuid4().hex[:8]}", _free_port()
    view = subprocess.Popen([sys.executable, "-m", "dsops.cli", "view", str(manifest), "--dataset", name,
                             "--report", str(report), "--port", str(port)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    browser = None
    try:
        log = []
        for line in view.stdout:  # the command prints "App: URL" once the server answers
            log.append(line)
            if line.startswith("App: "):
                break
        else:
            pytest.fail("dsops view exited before serving the App:\n" + "".join(log))
        assert len(fo.load_dataset(name)) == n
        browser = Chromium(tmp_path / "chromium-profile")
        browser.call("Network.enable", session=True)
        browser.call("Page.navigate", session=True, url=f"http://localhost:{port}/datasets/{name}")
        deadline, shown, count = time.monotonic() + 90, 0, None
        while time.monotonic() < deadline and (shown < min(n, 12) or count != f"{n} samples"):
            time.sleep(0.5)
            shown, count = browser.evaluate(LOADED_JS) or 0, browser.evaluate(COUNT_JS)
        png = base64.b64decode(browser.call("Page.captureScreenshot", session=True, format="png")["data"])
        (tmp_path / "app.png").write_bytes(png)
        assert count == f"{n} samples", f"the App says {count!r} (screenshot: {tmp_path / 'app.png'})"
        assert shown >= min(n, 12), f"{shown} thumbnails rendered (screenshot: {tmp_path / 'app.png'})"
        assert browser.evaluate("document.title") == "FiftyOne"
        hosts = {urlparse(u).hostname for u in browser.requested_urls() if u.startswith("http")}
        # the App's stylesheet links Google Fonts (a font request, not tracking); nothing else leaves the machine
        assert hosts - {"localhost", "127.0.0.1", "fonts.googleapis.com", "fonts.gstatic.com"} == set()

        # Tag one sample `exclude` the way a user does: tick its checkbox, open the tagger, type, Enter, Apply.
        browser.evaluate("document.querySelector('[data-cy=looker-checkbox-input-]').click()")
        browser.wait_for("document.querySelector('[data-cy=selection-count-container]')?.textContent", "1")
        browser.evaluate("document.querySelector('[data-cy=action-tag-sample-labels]').click()")
        # the tagger must know about the selection before typing, or the tag goes to every sample in the view
        browser.wait_for("document.querySelector('[data-cy=sample-tag-input]')?.placeholder", "+ tag selected sample")
        browser.evaluate("document.querySelector('[data-cy=sample-tag-input]').focus()")
        browser.call("Input.insertText", session=True, text="exclude")
        browser.press_enter()
        browser.wait_for("document.querySelector('[data-cy=popout]')?.innerText.includes('exclude\\n1')", True)
        browser.evaluate(APPLY_JS + ".click()")
        ds = fo.load_dataset(name)
        deadline = time.monotonic() + 30
        while ds.count_sample_tags().get("exclude") != 1 and time.monotonic() < deadline:
            time.sleep(0.5)
            ds.reload()
        assert ds.count_sample_tags().get("exclude") == 1, "the App's tag did not reach the database"
        excluded = ds.match_tags("exclude").values("key")
        curated = tmp_path / "curated.jsonl"
        assert main(["tags", "pull", str(manifest), "--dataset", name, "-o", str(curated), "--drop-excluded"]) == 0
        kept = [s.key for s in Manifest.read(curated).samples]
        assert len(kept) == n - 1 and excluded[0] not in kept
    finally:
        if browser is not None:
            browser.close()
        stop_view(view, name)
