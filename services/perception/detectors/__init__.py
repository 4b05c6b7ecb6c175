"""Object detectors, chosen by name: `color` (default, HSV segmentation) and `yolo` (ONNX Runtime)."""

from services.perception.detectors.base import Detection, Detector
from services.perception.detectors.color import ColorDetector, ColorDetectorConfig
from services.perception.detectors.registry import (
    DEFAULT_DETECTOR,
    detector_config_type,
    detector_names,
    make_detector,
    register_detector,
)
from services.perception.detectors.yolo import YoloDetector, YoloDetectorConfig

__all__ = [
    "DEFAULT_DETECTOR",
    "ColorDetector",
    "ColorDetectorConfig",
    "Detection",
    "Detector",
    "YoloDetector",
    "YoloDetectorConfig",
    "detector_config_type",
    "detector_names",
    "make_detector",
    "register_detector",
]
