"""Ingest throughput on DroneNet: full validation (every image decoded), header-only, and FiftyOne's YOLOv5
import of the same files in the same run.

    .venv/bin/python benchmarks/ingest.py [--dronenet PATH] [--repeat 2]

Prints images/s for each (best of --repeat interleaved rounds) and the ratio to FiftyOne. The machine's load
average is printed with the numbers: on a shared 2-core box the figures move with whatever else runs.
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


def interleaved(cases: dict, repeat: int) -> dict:
    """Run every case once per round, ``repeat`` rounds, and keep each case's fastest (images, seconds): on a
    shared machine the load moves by the minute, and round-robin puts every case under the same swings."""
    best: dict = {}
    for _ in range(repeat):
        for label, fn in cases.items():
            t = time.perf_counter()
            n = fn()
            dt = time.perf_counter() - t
            if label not in best or dt < best[label][1]:
                best[label] = (n, dt)
    return best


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
    from concurrent.futures import ThreadPoolExecutor

    import cv2
    import numpy as np

    def dsops_ingest(decode: bool):
        def fn():
            m, r = ingest(spec, name="bench", decode=decode, progress=False)
            assert r.balanced and r.images_seen == len(m.samples) == 2664
            return r.images_seen
        return fn

    # the ceiling for full validation: cv2.imdecode alone of the same (pre-read) bytes, same thread count
    datas = [p.read_bytes() for p in sorted((dn / "images").iterdir())]
    flags = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION

    def decode_all():
        with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
            return sum(1 for _ in pool.map(lambda b: cv2.imdecode(np.frombuffer(b, np.uint8), flags), datas))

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

    cases = {"dsops ingest, full decode": dsops_ingest(True), "dsops ingest, header-only": dsops_ingest(False),
             "cv2.imdecode alone (bytes already in memory)": decode_all,
             "FiftyOne YOLOv5DatasetImporter (parse only)": parse_only}
    try:
        from dsops.curate import fiftyone_db

        # FiftyOne attaches to any running database service of this user; time the import in that one if one
        # is up (a uniquely named dataset, deleted afterwards), else start our own
        running = [path for _, path in fiftyone_db.running_db_services() if path]
        info = fiftyone_db.connect(running[0] if running else os.environ["FIFTYONE_DATABASE_DIR"])
        print(f"FiftyOne database: mongod {info.mongod_version} serving {info.database_dir}")

        def full_import():
            name = f"dsops-bench-ingest-{os.getpid()}"
            if fo.dataset_exists(name):
                fo.delete_dataset(name)
            ds = fo.Dataset.from_dir(dataset_dir=str(d), dataset_type=fo.types.YOLOv5Dataset, split="train",
                                     name=name, progress=False)
            count = len(ds)
            ds.delete()
            return count

        cases["FiftyOne Dataset.from_dir(YOLOv5Dataset) into its DB"] = full_import
    except Exception as e:  # the DB is another engineer's part: report it, still time FiftyOne's parser
        print(f"FiftyOne database did not start ({type(e).__name__}: {e}); timed its parser only")
    rows = interleaved(cases, args.repeat)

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
