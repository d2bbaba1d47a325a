"""Ingest throughput on DroneNet: full validation (every image decoded), header-only, and FiftyOne's YOLOv5
import of the same files in the same run.

    .venv/bin/python benchmarks/ingest.py [--dronenet PATH] [--repeat 2]

Prints images/s for each (best of --repeat runs) and the ratio to FiftyOne. The machine's load average is printed
with the numbers: on a shared 2-core box the figures move with whatever else runs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("FIFTYONE_DO_NOT_TRACK", "true")
BENCH_DIR = ROOT / ".dsops" / "bench-ingest"
os.environ.setdefault("FIFTYONE_DATABASE_DIR", str(BENCH_DIR / "fiftyone-db"))


def best(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def yolov5_layout(dronenet: Path) -> Path:
    """The same files in FiftyOne's YOLOv5 layout (symlinks, nothing copied): images/, labels/, dataset.yaml."""
    d = BENCH_DIR / "dronenet-yolov5"
    d.mkdir(parents=True, exist_ok=True)
    for name, target in (("images", dronenet / "images"), ("labels", dronenet / "normalized-labels")):
        link = d / name
        if not link.is_symlink():
            link.symlink_to(target, target_is_directory=True)
    (d / "dataset.yaml").write_text(f"path: {d}\ntrain: ./images/\nnames:\n  0: Drone\n")
    return d


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dronenet", default=str(ROOT.parent / "shared" / "datasets" / "drone-net"))
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    dn = Path(args.dronenet)
    if not (dn / "images").is_dir():
        print(f"DroneNet not found at {dn}")
        return 1

    from dsops.ingest import SourceSpec, ingest

    spec = [SourceSpec(str(dn / "normalized-labels"), "yolo", "generalization", images=str(dn / "images"),
                       classes=str(dn / "drone.names"))]
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs")
    rows = {}
    for label, decode in (("dsops ingest, full decode", True), ("dsops ingest, header-only", False)):
        dt, (m, r) = best(lambda: ingest(spec, name="bench", decode=decode, progress=False), args.repeat)
        assert r.balanced and r.images_seen == len(m.samples)
        rows[label] = (r.images_seen, dt)

    # the ceiling for full validation: cv2.imdecode alone of the same (pre-read) bytes, in the same thread count
    from concurrent.futures import ThreadPoolExecutor

    import cv2
    import numpy as np

    datas = [p.read_bytes() for p in sorted((dn / "images").iterdir())]
    flags = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION

    def decode_all():
        with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
            return sum(1 for _ in pool.map(lambda b: cv2.imdecode(np.frombuffer(b, np.uint8), flags), datas))

    dt, n = best(decode_all, args.repeat)
    rows["cv2.imdecode alone (bytes already in memory)"] = (n, dt)

    d = yolov5_layout(dn)
    import fiftyone as fo
    import fiftyone.utils.yolo as fouy

    def parse_only():
        n = 0
        importer = fouy.YOLOv5DatasetImporter(str(d), split="train")
        with importer:
            for _ in importer:
                n += 1
        return n

    dt, n = best(parse_only, args.repeat)
    rows["FiftyOne YOLOv5DatasetImporter (parse only)"] = (n, dt)
    try:
        from dsops.curate import fiftyone_db

        fiftyone_db.connect(os.environ["FIFTYONE_DATABASE_DIR"])

        def full_import():
            name = "dsops-bench-ingest"
            if fo.dataset_exists(name):
                fo.delete_dataset(name)
            ds = fo.Dataset.from_dir(dataset_dir=str(d), dataset_type=fo.types.YOLOv5Dataset, split="train",
                                     name=name, progress=False)
            count = len(ds)
            ds.delete()
            return count

        dt, n = best(full_import, args.repeat)
        rows["FiftyOne Dataset.from_dir(YOLOv5Dataset) into its DB"] = (n, dt)
    except Exception as e:  # the DB is another engineer's part: report it, still print the parser timing
        print(f"FiftyOne database did not start ({type(e).__name__}: {e}); timed its parser only")

    ref = rows.get("FiftyOne Dataset.from_dir(YOLOv5Dataset) into its DB",
                   rows["FiftyOne YOLOv5DatasetImporter (parse only)"])
    ref_rate = ref[0] / ref[1]
    print(f"{'':52} {'images':>7} {'seconds':>8} {'img/s':>8} {'vs FiftyOne':>12}")
    for label, (n, dt) in rows.items():
        print(f"{label:52} {n:7d} {dt:8.2f} {n / dt:8.0f} {n / dt / ref_rate:11.2f}x")
    print(f"load average after:  {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print("(FiftyOne's YOLO import reads label files only: it neither opens nor decodes an image)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
