"""The reference side of benchmarks/train.py: Ultralytics trains, times and predicts; run ONLY by the reference
interpreter (a scratch venv with ultralytics; dsops is not importable there and not needed).

    REF/bin/python benchmarks/train_reference.py SPEC.json RESULT.json

SPEC (written by benchmarks/train.py): data (data.yaml), model (a YAML path, or an Ultralytics model name such
as yolo11n.yaml), imgsz, batch, epochs, seed, optimizer, lr0, close_mosaic, deterministic, cache, threads
(0: Ultralytics' own choice), val (bool), project (scratch folder), predict ([{key, path}] or []), conf, iou.

RESULT: versions, threads / workers as used, per-epoch train time and img/s (training part only: from
on_train_epoch_start to on_train_epoch_end, loader included, as dsops counts it), wall_s (train() call to the last
epoch's on_fit_epoch_end: setup + epochs + per-epoch validation), total_s (+ its final re-validation of best.pt),
Ultralytics' own val of the last epoch's EMA, and that EMA's predictions on ``predict`` in original-image pixels
(boxes scored by dsops' evaluator in the parent).

Offline: train.py sets YOLO_OFFLINE=1 (no DNS probe, no analytics), YOLO_AUTOINSTALL=false (no pip at run time)
and YOLO_CONFIG_DIR to a scratch folder. check_det_dataset() still asks for Arial.ttf (an HTTP HEAD to the
assets URL, whatever YOLO_OFFLINE says) unless a file of that name is in the config folder, so one is put there
(matplotlib's DejaVuSans: plots are off, the font is never drawn with). amp=False: its AMP check would download
weights (it runs on CUDA only anyway).
"""
from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path


def offline_font(config_dir: Path) -> None:
    """Arial.ttf in Ultralytics' config folder, so its font check finds a local file instead of asking the web."""
    import matplotlib

    target = config_dir / "Arial.ttf"
    if not target.exists():
        config_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf", target)


def main(spec_path: str, result_path: str) -> int:
    spec = json.loads(Path(spec_path).read_text())
    import torch
    import ultralytics
    from ultralytics import YOLO, settings
    from ultralytics.utils import USER_CONFIG_DIR

    offline_font(USER_CONFIG_DIR)  # $YOLO_CONFIG_DIR/Ultralytics

    settings.update({"sync": False, "mlflow": False, "tensorboard": False, "wandb": False})
    epochs: list[dict] = []
    marks: dict = {}

    def pretrain_start(trainer):  # after its select_device(), which sets torch threads to min(8, cores - 1)
        if spec["threads"]:
            torch.set_num_threads(spec["threads"])

    def epoch_start(trainer):
        marks.setdefault("threads", torch.get_num_threads())
        marks["workers"] = trainer.train_loader.num_workers
        marks["t"] = time.perf_counter()

    def epoch_end(trainer):  # before its validation
        dt = time.perf_counter() - marks["t"]
        n = len(trainer.train_loader.dataset)
        epochs.append({"epoch": trainer.epoch, "train_s": round(dt, 2), "img_s": round(n / dt, 2), "images": n})

    def fit_epoch_end(trainer):  # also called by final_eval() with epoch + 1: keep the schedule's last epoch
        if trainer.epoch == spec["epochs"] - 1 and "wall_s" not in marks:
            marks["wall_s"] = time.perf_counter() - marks["t0"]
            marks["val"] = {"mAP50": trainer.metrics.get("metrics/mAP50(B)"),
                            "mAP50_95": trainer.metrics.get("metrics/mAP50-95(B)")}

    model = YOLO(spec["model"], task="detect")
    for event, fn in (("on_pretrain_routine_start", pretrain_start), ("on_train_epoch_start", epoch_start),
                      ("on_train_epoch_end", epoch_end), ("on_fit_epoch_end", fit_epoch_end)):
        model.add_callback(event, fn)
    marks["t0"] = time.perf_counter()
    model.train(data=spec["data"], imgsz=spec["imgsz"], batch=spec["batch"], epochs=spec["epochs"],
                seed=spec["seed"], optimizer=spec["optimizer"], lr0=spec["lr0"], close_mosaic=spec["close_mosaic"],
                deterministic=spec["deterministic"], cache="ram" if spec["cache"] else False, val=spec["val"],
                device="cpu", amp=False, plots=False, pretrained=False, project=spec["project"], name="run",
                exist_ok=True, verbose=False)
    total = time.perf_counter() - marks["t0"]
    last = Path(model.trainer.last)
    preds, predict_s = {}, None
    if spec["predict"]:
        t0 = time.perf_counter()
        net = YOLO(str(last))  # the last epoch's EMA, as dsops' rows report theirs
        for item in spec["predict"]:
            r = net.predict(item["path"], imgsz=spec["imgsz"], conf=spec["conf"], iou=spec["iou"], max_det=300,
                            device="cpu", verbose=False)[0]
            b = r.boxes
            preds[item["key"]] = {"xyxy": b.xyxy.tolist(), "conf": b.conf.tolist(), "cls": b.cls.int().tolist()}
        predict_s = round(time.perf_counter() - t0, 1)
    result = {"versions": {"ultralytics": ultralytics.__version__, "torch": torch.__version__,
                           "python": sys.version.split()[0]},
              "threads": marks.get("threads"), "workers": marks.get("workers"), "epochs": epochs,
              "wall_s": round(marks.get("wall_s", total), 1), "total_s": round(total, 1),
              "ultralytics_val": marks.get("val"), "weights": str(last), "predictions": preds,
              "predict_s": predict_s}
    Path(result_path).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
