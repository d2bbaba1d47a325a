"""Run-folder plots (matplotlib, Agg): loss and metric curves, PR curve, confusion matrix, label distribution."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_results(rows: list[dict], path: Path) -> None:
    plt = _plt()
    keys = ["train/box", "train/cls", "train/dfl", "metrics/precision", "metrics/recall", "metrics/mAP50",
            "metrics/mAP50-95", "lr/pg1"]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6), tight_layout=True)
    ep = [r["epoch"] for r in rows]
    for ax, k in zip(axes.ravel(), keys):
        ys = [r.get(k) for r in rows]
        pts = [(e, y) for e, y in zip(ep, ys) if y is not None]
        if pts:
            ax.plot(*zip(*pts), marker=".")
        ax.set_title(k)
        ax.set_xlabel("epoch")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_pr(curves: dict, names: list[str], path: Path) -> None:
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5), tight_layout=True)
    for c, n in enumerate(names):
        if curves["n_gt"][c] == 0:
            continue
        r, p = curves["recall"][c], curves["precision"][c]
        a.plot(r, p, label=n)
        b.plot(curves["conf"], curves["f1"][c], label=n)
    a.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02), title="PR curve (IoU 0.5)")
    b.set(xlabel="confidence", ylabel="F1", xlim=(0, 1), ylim=(0, 1.02), title="F1 vs confidence")
    a.legend(fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_confusion(cm: np.ndarray, names: list[str], path: Path) -> None:
    plt = _plt()
    labels = list(names) + ["background"]
    fig, ax = plt.subplots(figsize=(1.2 * len(labels) + 3, 1.0 * len(labels) + 2.5), tight_layout=True)
    ax.imshow(cm, cmap="Blues")
    ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    ax.set(xlabel="true", ylabel="predicted", title="confusion matrix (IoU 0.5, max-F1 confidence)")
    for (i, j), v in np.ndenumerate(cm):
        ax.text(j, i, str(v), ha="center", va="center", fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_labels(samples, names: list[str], path: Path) -> None:
    """Class counts, and box centre / size distributions in normalised image coordinates."""
    plt = _plt()
    cls, cx, cy, w, h = [], [], [], [], []
    for s in samples:
        for b in s.boxes:
            cls.append(b.cls)
            x, y, bw, bh = b.cxcywh_norm(s.width, s.height)
            cx.append(x), cy.append(y), w.append(bw), h.append(bh)
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(14, 4), tight_layout=True)
    a.bar(range(len(names)), np.bincount(np.asarray(cls, int), minlength=len(names))[:len(names)])
    a.set_xticks(range(len(names)), names, rotation=45, ha="right")
    a.set_title("instances per class")
    b.hist2d(cx or [0], cy or [0], bins=30, range=[[0, 1], [0, 1]], cmap="Blues")
    b.set(title="box centres", xlabel="x", ylabel="y")
    b.invert_yaxis()
    c.hist2d(w or [0], h or [0], bins=30, range=[[0, 1], [0, 1]], cmap="Blues")
    c.set(title="box sizes", xlabel="width", ylabel="height")
    fig.savefig(path, dpi=100)
    plt.close(fig)
