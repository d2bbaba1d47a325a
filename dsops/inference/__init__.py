"""Running a model, the one way: backends (PyTorch, ONNX / ORT INT8, RKNN on the board), the letterbox, the numpy
post-processing of both exported heads, what "the model" names (run folder or checkpoint), and prediction over
manifest samples. Numpy-only on import (the board has no torch)."""
from dsops.inference.backends import (Backend, OnnxBackend, RknnLiteBackend, TorchBackend, latency_ms, load_backend,
                                      ort_session)
from dsops.inference.letterbox import Letterbox, letterbox, to_input_tensor
from dsops.inference.postprocess import Detections, decode_rknn, nms, postprocess_decoded, postprocess_rknn
from dsops.inference.predict import predict
from dsops.inference.weights import Weights, model_file, resolve_weights

__all__ = ["Backend", "OnnxBackend", "RknnLiteBackend", "TorchBackend", "latency_ms", "load_backend", "ort_session",
           "Letterbox", "letterbox", "to_input_tensor", "Detections", "decode_rknn", "nms", "postprocess_decoded",
           "postprocess_rknn", "predict", "Weights", "model_file", "resolve_weights"]
