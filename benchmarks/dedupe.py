"""Dedupe speed: DroneNet end to end (cold and cached) and the Hamming search on 100k synthetic images' hashes.

    .venv/bin/python benchmarks/dedupe.py                  # both parts
    .venv/bin/python benchmarks/dedupe.py --n 100000 --skip-dronenet

Prints measured seconds; numbers depend on the machine and on what else runs on it (say so when you quote them).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DRONENET = Path(os.environ.get("DSOPS_DRONENET", ROOT.parent / "shared" / "datasets" / "drone-net"))


def dronenet(tmp: Path) -> None:
    from dsops.similarity import duplicates, plant
    from dsops.ingest import ClassMap, SourceSpec, ingest

    spec = SourceSpec(str(DRONENET / "normalized-labels"), "yolo", "generalization",
                      images=str(DRONENET / "images"), classes=str(DRONENET / "drone.names"))
    m, _ = ingest([spec], name="dronenet", class_map=ClassMap(rename={"Drone": "drone"}), progress=False)
    cache = tmp / "cache.json"
    for label in ("cold (hash + check)", "cached"):
        t = time.perf_counter()
        res = duplicates.find_duplicates(m, cache=cache)
        dt = time.perf_counter() - t
        sizes = sorted((len(c) for c in res.clusters), reverse=True)
        print(f"DroneNet {len(m)} images, {label}: {dt:.1f} s; {res.candidates} candidates, {len(res.near)} near "
              f"pairs, {len(res.clusters)} clusters ({sum(sizes)} images, largest {sizes[:5]}), "
              f"{len(res.conflicts)} label conflicts")
    t = time.perf_counter()
    pm, pairs = plant.plant(m, tmp / "planted", 180, seed=1)
    res = duplicates.find_duplicates(pm, cache=cache)
    r = plant.recall(res.links(), pm, pairs)
    print(f"DroneNet + 180 planted copies: recall {r['found']}/{r['planted']} "
          + ", ".join(f"{k} {v['found']}/{v['planted']}" for k, v in r["by_transform"].items())
          + f"; {time.perf_counter() - t:.1f} s")


def synthetic(n: int, radius: int) -> None:
    """n images' hash sets (11 windows each): random codes, 5 % of them planted copies a few bits away."""
    from dsops.similarity.duplicates import candidate_pairs
    from dsops.similarity.phash import WINDOWS

    rng = np.random.default_rng(0)
    k = len(WINDOWS)
    hashes = rng.integers(0, 2 ** 64 - 1, size=(n, k), dtype=np.uint64, endpoint=True)
    chosen = rng.choice(n, size=2 * (n // 20), replace=False)   # disjoint: no copy is another pair's original
    copies, originals = chosen[: n // 20], chosen[n // 20:]
    for c, o in zip(copies, originals):
        flips = rng.choice(64, size=int(rng.integers(0, radius + 1)), replace=False)
        mask = np.uint64(sum(1 << int(b) for b in flips))
        hashes[c, 0] = hashes[o, int(rng.integers(k))] ^ mask   # a copy's full hash near one of the original's windows
    t = time.perf_counter()
    pairs = candidate_pairs(hashes, radius)
    dt = time.perf_counter() - t
    want = {(min(int(a), int(b)), max(int(a), int(b))) for a, b in zip(copies, originals) if a != b}
    got = {(p.a, p.b) for p in pairs}
    print(f"{n} synthetic images x {k} window hashes, radius {radius}: {dt:.1f} s for the candidate search "
          f"({len(pairs)} pairs; planted found {len(want & got)}/{len(want)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--radius", type=int, default=10)
    ap.add_argument("--skip-dronenet", action="store_true")
    args = ap.parse_args()
    print(f"cpu cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    synthetic(args.n, args.radius)
    if not args.skip_dronenet:
        if not (DRONENET / "images").is_dir():
            print(f"DroneNet not found at {DRONENET} (set DSOPS_DRONENET); skipped")
        else:
            with tempfile.TemporaryDirectory() as tmp:
                dronenet(Path(tmp))


if __name__ == "__main__":
    main()
