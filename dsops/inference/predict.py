"""A backend over manifest samples: read (the one image reader) -> letterbox -> Backend.run -> post-process."""
from __future__ import annotations

import time

from dsops.core.image import read_image
from dsops.core.manifest import Manifest
from dsops.core.progress import progress_bar
from dsops.core.types import Sample
from dsops.inference.backends import Backend
from dsops.inference.letterbox import letterbox
from dsops.inference.postprocess import Detections


def predict(backend: Backend, manifest: Manifest, samples: list[Sample], conf: float = 0.001, iou: float = 0.7,
            max_det: int = 300, batch: int = 16, speed: dict | None = None,
            progress: bool = False) -> dict[str, Detections]:
    """-> {sample.key: Detections in original-image pixels}, at the backend's input size. ``speed``, if given,
    receives ms per image for "preprocess", "inference" and "postprocess"."""
    import numpy as np

    out: dict[str, Detections] = {}
    t_pre = t_inf = t_post = 0.0
    chunks = progress_bar(range(0, len(samples), batch), desc="predict", unit="batch", enabled=progress)
    for start in chunks:
        part = samples[start:start + batch]
        t0 = time.perf_counter()
        boxed = [letterbox(read_image(manifest.image_path(s)), backend.imgsz) for s in part]
        x = np.stack([img for img, _ in boxed])
        t1 = time.perf_counter()
        y = backend.run(x)
        t2 = time.perf_counter()
        for i, (s, (_, lb)) in enumerate(zip(part, boxed)):
            out[s.key] = backend.postprocess(y, i, lb, conf=conf, iou=iou, max_det=max_det)
        t3 = time.perf_counter()
        t_pre, t_inf, t_post = t_pre + t1 - t0, t_inf + t2 - t1, t_post + t3 - t2
    if speed is not None and samples:
        n = len(samples)
        speed.update(preprocess=1e3 * t_pre / n, inference=1e3 * t_inf / n, postprocess=1e3 * t_post / n,
                     batch=batch)
    return out
