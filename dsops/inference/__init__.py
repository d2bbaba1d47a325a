"""Image pre-processing (letterbox) and numpy post-processing of detector outputs (decoded and rknn heads)."""
from dsops.inference.letterbox import Letterbox, letterbox, to_input_tensor
from dsops.inference.postprocess import (Detections, box_iou, box_overlap, decode_rknn, nms, postprocess_decoded,
                                         postprocess_rknn)

__all__ = ["Letterbox", "letterbox", "to_input_tensor", "Detections", "box_iou", "box_overlap", "decode_rknn", "nms",
           "postprocess_decoded", "postprocess_rknn"]
