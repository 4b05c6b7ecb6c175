"""Colour-segmentation detector for the task objects (the default; needs no model weights).

Per object class: HSV range → morphological open (drop speckle) and close (fill specular holes) →
connected components → components of at least the class's minimum area, largest first.
"""

from __future__ import annotations

import cv2
import msgspec
import numpy as np

from services.perception.detectors.base import Detection, Detector, check_rgb_frame
from services.perception.objects import ObjectClass, ObjectTable, hsv_mask, load_object_table


class ColorDetectorConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """objects_path: an object table TOML (None = the packaged objects.toml); kernel sizes in pixels."""

    objects_path: str | None = None
    open_px: int = 3
    close_px: int = 5
    masks: bool = True

    def __post_init__(self) -> None:
        if self.open_px < 0 or self.close_px < 0:
            raise ValueError(f"open_px and close_px must be >= 0, got {self.open_px}, {self.close_px}")


def _kernel(size: int) -> np.ndarray | None:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)) if size > 1 else None


class ColorDetector(Detector):
    name = "color"

    def __init__(self, config: ColorDetectorConfig | None = None, table: ObjectTable | None = None):
        self.config = config or ColorDetectorConfig()
        self.table = table or load_object_table(self.config.objects_path)
        self._open = _kernel(self.config.open_px)
        self._close = _kernel(self.config.close_px)

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.table.names

    def detect(self, color_rgb: np.ndarray) -> list[Detection]:
        check_rgb_frame(color_rgb)
        hsv = cv2.cvtColor(color_rgb, cv2.COLOR_RGB2HSV)
        # min areas are given at the reference width; area grows with the square of resolution
        area_scale = (color_rgb.shape[1] / self.table.min_area_reference_width_px) ** 2
        detections: list[Detection] = []
        for obj in self.table.objects:
            detections.extend(self._detect_class(hsv, obj, obj.min_area_px * area_scale))
        return detections

    def segment(self, hsv: np.ndarray, obj: ObjectClass) -> np.ndarray:
        """The cleaned uint8 mask of one class in an OpenCV HSV image."""
        mask = hsv_mask(hsv, obj)
        if self._open is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        if self._close is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close)
        return mask

    def _detect_class(self, hsv: np.ndarray, obj: ObjectClass, min_area: float) -> list[Detection]:
        _, labels, stats, centroids = cv2.connectedComponentsWithStats(self.segment(hsv, obj), connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        keep = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= min_area]
        return [self._detection(obj.name, i, labels, stats[i], centroids[i]) for i in keep[: obj.max_instances]]

    def _detection(
        self, name: str, label: int, labels: np.ndarray, stat: np.ndarray, centroid: np.ndarray
    ) -> Detection:
        x, y, w, h = (int(v) for v in stat[:4])
        rows, cols = labels.shape
        mask = None
        if self.config.masks:
            mask = np.zeros(labels.shape, dtype=bool)
            mask[y : y + h, x : x + w] = labels[y : y + h, x : x + w] == label
        truncated = x == 0 or y == 0 or x + w == cols or y + h == rows
        # segmentation has no confidence of its own: every kept component scores 1
        return Detection(
            class_name=name,
            score=1.0,
            box=(float(x), float(y), float(w), float(h)),
            centre=(float(centroid[0]), float(centroid[1])),
            mask=mask,
            truncated=truncated,
        )
