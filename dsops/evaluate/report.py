"""The evaluation report as Markdown: overall, per class, per subset (the paper's Tables 5 and 6), speed."""
from __future__ import annotations


def _f(v, digits: int = 3) -> str:
    return "—" if v is None or v != v else f"{v:.{digits}f}"


def markdown(r: dict) -> str:
    lines = [f"# Evaluation of `{r['model']}` on split `{r['split']}`" + (f", subset `{r['subset']}`" if r.get("subset") else ""),
             "",
             f"weights `{r['weights']}` (epoch {r['epoch']}), manifest version `{r['manifest']['version']}`, "
             f"imgsz {r['imgsz']}, NMS conf {r['nms']['conf']} IoU {r['nms']['iou']}, {r['device']} {r['numerics']}; "
             f"P and R at the max-F1 confidence {r['conf']:.3f}",
             "",
             "| scope | images | instances | P | R | mAP50 | mAP50-95 |",
             "|---|---:|---:|---:|---:|---:|---:|",
             f"| all | {r['images']} | {r['instances']} | {_f(r['precision'])} | {_f(r['recall'])} | "
             f"{_f(r['mAP50'])} | {_f(r['mAP50_95'])} |"]
    for name, c in r["per_class"].items():
        lines.append(f"| class `{name}` | | {c['instances']} | {_f(c['precision'])} | {_f(c['recall'])} | "
                     f"{_f(c['mAP50'])} | {_f(c['mAP50_95'])} |")
    for name, s in r.get("per_subset", {}).items():
        lines.append(f"| subset `{name}` | {s['images']} | {s['instances']} | {_f(s['precision'])} | "
                     f"{_f(s['recall'])} | {_f(s['mAP50'])} | {_f(s['mAP50_95'])} |")
    sp = r.get("speed_ms", {})
    lines += ["", "| params | GFLOPs | preprocess ms/img | inference ms/img | postprocess ms/img |",
              "|---:|---:|---:|---:|---:|",
              f"| {r['params'] / 1e6:.2f} M | {_f(r['gflops'], 1)} | {_f(sp.get('preprocess'), 2)} | "
              f"{_f(sp.get('inference'), 2)} | {_f(sp.get('postprocess'), 2)} |", ""]
    return "\n".join(lines)
