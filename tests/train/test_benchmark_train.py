"""benchmarks/train.py without a reference interpreter: the stored reference row it shows must be the one measured on
this kind of CPU, and say so where it is not (an img/s from another CPU compares with nothing here)."""
from __future__ import annotations

import json

from dsops.core.cpus import parse_cpuinfo
from tests.conftest import ROOT, load_benchmark


def test_the_stored_reference_is_this_cpus_or_says_it_is_another():
    bench = load_benchmark("train")
    zen3 = parse_cpuinfo("cpu family : 25\nmodel : 1\nmodel name : AMD EPYC\nflags : avx avx2 fma\n")
    zen5 = parse_cpuinfo("cpu family : 26\nmodel : 2\nmodel name : AMD EPYC\nflags : avx2 avx512f avx512_bf16\n")
    other = parse_cpuinfo("cpu family : 6\nmodel : 143\nmodel name : Intel Xeon\nflags : avx2 avx512f amx_bf16\n")
    a, b, c = (bench.stored_reference("adg-yolo", cpu) for cpu in (zen3, zen5, other))
    assert a["img_s"] == 12.73 and "Zen 3" in a["row"] and "ANOTHER CPU" not in a["row"]
    assert b["img_s"] == 27.8 and "Zen 5" in b["row"] and "ANOTHER CPU" not in b["row"]
    assert "ANOTHER CPU" in c["row"] and c["model"] == "adg-yolo"
    assert bench.stored_reference("yolo11n", zen5) is None
    # the default arguments are the stored schedule; another epoch count is said to be one
    args = bench.argparse.Namespace(images=400, val_images=100, imgsz=320, batch=16, epochs=10, optimizer="SGD",
                                    lr0=0.01, seed=0)
    assert "schedule" not in bench.stored_reference("adg-yolo", zen5, bench.schedule_of(args))["row"]
    args.epochs = 30
    assert "another schedule" in bench.stored_reference("adg-yolo", zen5, bench.schedule_of(args))["row"]
    # each stored figure is the reference row of the results file it came from
    ref = next(r for r in json.loads((ROOT / "benchmarks/results/train-vs-ultralytics-amd-epyc-zen5-e10.json")
                                     .read_text())["rows"] if r["row"].startswith("Ultralytics"))
    assert (round(ref["img_s"], 1), ref["wall_s"], round(ref["mAP50"], 3)) == (b["img_s"], b["wall_s"], b["mAP50"])
