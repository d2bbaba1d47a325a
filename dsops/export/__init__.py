"""INT8 export: calibration set, ONNX Runtime QDQ, RKNN Toolkit 2 (isolated env + worker), accuracy gate, export
manifest and model card. The exported models run on dsops.inference (the board: dsops.inference.rknn_lite).

    dsops rknn setup                                   # once: the isolated RKNN Toolkit 2 environment
    dsops export int8 runs/adg --manifest m.jsonl -o exports/adg

Modules: config (settings), calibration (which images), inputs (letterboxed arrays), ort_int8, rknn_env,
rknn_convert (main side) / rknn_worker (runs in the toolkit env), accuracy (cosine, table, gate), card, int8
(the orchestration). Nothing here is imported by ``import dsops.export``.
"""
