"""Where INT8 error enters an ONNX Runtime QDQ model: per-tensor signal-to-quantization-noise ratio (SQNR, dB)
of the INT8 model's activations against FP32, on held-out test images of an export folder.

    .venv/bin/python benchmarks/int8_layers.py exports/adg [--images 4] [--worst 15]

Reads model-fp32.onnx, model-int8.onnx and export.json (for the manifest and the evaluation split) from the
folder `dsops export int8` wrote. Uses ONNX Runtime's own tensor comparison (onnxruntime.quantization.qdq_loss_debug):
both models get every intermediate tensor as an output, run on the same letterboxed images, and each tensor's
SQNR is 10 log10(|fp32|^2 / |fp32 - int8|^2) over all images. Prints the graph outputs and the worst tensors.
A tensor whose SQNR falls far below its inputs' is where the error is made; a steady fall is accumulation.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("export", type=Path, help="a folder written by `dsops export int8`")
    ap.add_argument("--images", type=int, default=4, help="held-out evaluation images to run (default 4)")
    ap.add_argument("--worst", type=int, default=15, help="how many of the worst tensors to list")
    args = ap.parse_args()

    from onnxruntime.quantization import qdq_loss_debug as dbg
    from onnxruntime.quantization.shape_inference import quant_pre_process

    from dsops.core.manifest import Manifest
    from dsops.export.inputs import prepare
    from dsops.export.ort_int8 import calibration_reader

    doc = json.loads((args.export / "export.json").read_text())
    manifest = Manifest.read(doc["dataset"]["manifest"])
    keys = doc["evaluation"]["cosine_images"][:args.images]
    samples = [s for s in manifest.samples if s.key in set(keys)]
    imgsz = doc["config"]["imgsz"]

    with tempfile.TemporaryDirectory(prefix="dsops-int8-layers-") as tmp:
        tmp = Path(tmp)
        images = prepare(manifest, samples, imgsz, tmp / "inputs")
        prep = tmp / "fp32-pre.onnx"
        quant_pre_process(str(args.export / "model-fp32.onnx"), str(prep), skip_symbolic_shape=True)
        fa, qa = tmp / "fp32-all.onnx", tmp / "int8-all.onnx"
        dbg.modify_model_output_intermediate_tensors(str(prep), str(fa))
        dbg.modify_model_output_intermediate_tensors(str(args.export / "model-int8.onnx"), str(qa))
        name = "images"
        cpu = ["CPUExecutionProvider"]
        f_act = dbg.collect_activations(str(fa), calibration_reader(name, images), execution_providers=cpu)
        q_act = dbg.collect_activations(str(qa), calibration_reader(name, images), execution_providers=cpu)
        match = dbg.create_activation_matching(q_act, f_act)
        err = dbg.compute_activation_error(match)
    sqnr = {k: v["xmodel_err"] for k, v in err.items() if "xmodel_err" in v}
    outputs = [k for k in sqnr if k.rsplit("_s", 1)[0] in ("box", "cls", "score_sum")]  # the rknn head's names
    print(f"{len(images)} held-out images, {len(sqnr)} tensors compared; SQNR in dB (higher is better)")
    print("\ngraph outputs:")
    for k in sorted(outputs):
        print(f"  {k:45s} {sqnr[k]:7.2f}")
    print(f"\nworst {args.worst} tensors:")
    for k, v in sorted(sqnr.items(), key=lambda kv: kv[1])[:args.worst]:
        print(f"  {k:45s} {v:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
