"""The pictures of the docs that a site build cannot make, written to docs/figures/ and named in SHOTS with what
made each (the docs test accepts a picture in docs/figures/ only when SHOTS names it).

    .venv/bin/python scripts/docs_screenshots.py fiftyone                         # docs/figures/fiftyone-app.jpg
    .venv/bin/python scripts/docs_screenshots.py quickstart --work work/quickstart

`fiftyone`: renders a small synthetic set (24 frames), ingests it, builds its FiftyOne dataset in a scratch
database, serves the App on 127.0.0.1 and photographs it with headless Chromium (/usr/bin/chromium;
`scripts/install.sh --test` installs it). About a minute and a half on 2 cores; everything but the picture is
written to a temporary folder and removed.

`quickstart`: copies the training curves and the flight plot of a finished `dsops run pipelines/quickstart.yaml`
(its workdir, `--work`) into docs/figures/. The data cards' plots need no copy: the site hook takes them from
data_cards/ at every build (scripts/docs_reference.py, FIGURES).
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DSOPS = [sys.executable, "-m", "dsops"]
CHROMIUM = "/usr/bin/chromium"

# picture (under docs/) -> (the sub-command that makes it, what it shows or the workdir file it copies)
SHOTS = {
    "figures/fiftyone-app.jpg": ("fiftyone", "the FiftyOne App on 24 synthetic frames (`dsops view`)"),
    "figures/quickstart.results.png": ("quickstart", "train/run/results.png"),
    "figures/quickstart.flights.png": ("quickstart", "deploy_eval/flights.png"),
}


def wait_http(url: str, seconds: float) -> None:
    end = time.time() + seconds
    while time.time() < end:
        try:
            urllib.request.urlopen(url, timeout=2).read(64)
            return
        except OSError:
            time.sleep(1)
    raise RuntimeError(f"{url} did not answer within {seconds:.0f} s")


def shoot(url: str, out: Path, size: str = "1400,860", wait_ms: int = 20000) -> None:
    """A screenshot of ``url``, stored as a JPEG (a PNG of photos is five times the size)."""
    from PIL import Image

    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        png = Path(tmp) / "shot.png"
        subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        f"--window-size={size}", f"--virtual-time-budget={wait_ms}", f"--screenshot={png}", url],
                       check=True, capture_output=True, timeout=120)
        Image.open(png).convert("RGB").save(out, quality=82, optimize=True)


def fiftyone(port: int) -> list[Path]:
    out = DOCS / "figures" / "fiftyone-app.jpg"
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        env = {**os.environ, "DSOPS_FIFTYONE_DB_DIR": str(t / "db"), "FIFTYONE_DO_NOT_TRACK": "true"}
        run = lambda *a: subprocess.run([*DSOPS, *a], check=True, env=env, cwd=tmp)  # noqa: E731
        run("synth", "data", "-n", "24", "--seed", "3")
        run("ingest", "data/annotations", "--format", "voc", "--images", "data/images", "--name", "docs-shot",
            "-o", "m.jsonl")
        app = subprocess.Popen([*DSOPS, "view", "m.jsonl", "--port", str(port)], env=env, cwd=tmp,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_http(f"http://127.0.0.1:{port}/", 180)
            shoot(f"http://127.0.0.1:{port}/datasets/docs-shot", out)
        finally:
            app.terminate()
            app.wait(30)
    return [out]


def quickstart(work: Path) -> list[Path]:
    written = []
    for uri, (what, src) in SHOTS.items():
        if what != "quickstart":
            continue
        if not (work / src).is_file():
            raise SystemExit(f"{work / src} does not exist: run `dsops run pipelines/quickstart.yaml` to the end "
                             f"first (workdir {work})")
        shutil.copyfile(work / src, DOCS / uri)
        written.append(DOCS / uri)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=sorted({w for w, _ in SHOTS.values()}))
    ap.add_argument("--port", type=int, default=5199, help="fiftyone: the App's port")
    ap.add_argument("--work", type=Path, default=ROOT / "work" / "quickstart", help="quickstart: its workdir")
    args = ap.parse_args(argv)
    paths = fiftyone(args.port) if args.what == "fiftyone" else quickstart(args.work)
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
