"""dsops: drone-detection data operations, from LabelImg annotations to INT8 models on the RK3588S."""
__version__ = "0.1.0"
