"""Synthetic drones with exact truth: pinhole-projected 3D-ish models on procedural backgrounds (`dsops synth`)."""
from dsops.optics.camera import PROFILES, Camera, get_camera
from dsops.optics.classes import CLASS_WIDTHS, CLASSES
from dsops.synth.dataset import (SequenceConfig, SynthConfig, SynthObject, read_truth, render_clip,
                                 render_crossing, render_dataset, render_image)
from dsops.synth.render import Pose

__all__ = ["CLASSES", "CLASS_WIDTHS", "Camera", "PROFILES", "Pose", "SequenceConfig", "SynthConfig", "SynthObject",
           "get_camera", "read_truth", "render_clip", "render_crossing", "render_dataset", "render_image"]
