"""A contact sheet of rendered images with their truth boxes, class names and distances: the first thing to look
at after `dsops synth` (is the data what I asked for?)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def contact_sheet(dataset: str | os.PathLike, out: str | os.PathLike, n: int = 16, cols: int = 4,
                  tile_w: int = 400) -> Path:
    import cv2

    from dsops.core.image import read_image
    from dsops.core.io import atomic_write_bytes
    from dsops.synth.dataset import read_truth

    dataset = Path(dataset)
    truth = read_truth(dataset)
    recs = truth["images"][:n]
    tiles = []
    for r in recs:
        img = read_image(dataset / r["image"], "bgr")
        s = tile_w / img.shape[1]
        img = cv2.resize(img, (tile_w, int(round(img.shape[0] * s))), interpolation=cv2.INTER_AREA)
        for o in r["objects"]:
            x1, y1, x2, y2 = (int(round(v * s)) for v in o["xyxy"])
            cv2.rectangle(img, (x1, y1), (x2, y2), (0, 0, 255), 1, cv2.LINE_AA)
            label = f"{o['cls']} {o['distance_m']:.1f}m"
            cv2.putText(img, label, (x1, max(10, y1 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 255), 1,
                        cv2.LINE_AA)
        tiles.append(img)
    if not tiles:
        raise ValueError("no images to preview")
    h = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, h - t.shape[0]), (0, 0), (0, 0))) for t in tiles]
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % cols)
    sheet = np.concatenate([np.concatenate(tiles[i:i + cols], 1) for i in range(0, len(tiles), cols)], 0)
    ok, buf = cv2.imencode(".jpg", sheet, [cv2.IMWRITE_JPEG_QUALITY, 90])
    out = Path(out)
    atomic_write_bytes(out, buf.tobytes())
    return out
