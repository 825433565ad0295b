"""Model backends behind small interfaces (``base``): the paper's models (``foundation``, optional extras and
local weights), backends that run here (``classical``: OpenCV SIFT matching and GrabCut; ``mediapipe_pose``),
and files saved beside the images (``sidecar``), which also carry ground truth rendered from the scenes."""

from locoman.perception.backends.base import (
    BackendUnavailable,
    CorrespondenceMatcher,
    DepthEstimator,
    Detection,
    Detector,
    HumanPose,
    ImageGenerator,
    PoseEstimator,
    Segmenter,
)

__all__ = [
    "BackendUnavailable",
    "CorrespondenceMatcher",
    "DepthEstimator",
    "Detection",
    "Detector",
    "HumanPose",
    "ImageGenerator",
    "PoseEstimator",
    "Segmenter",
]
