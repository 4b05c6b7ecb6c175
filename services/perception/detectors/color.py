"""Colour-segmentation detector for the task objects (the default; needs no model weights).

Per object class: HSV range → morphological open (drop speckle) and close (fill specular holes) →
connected components → components of at least the class's minimum area, largest first.

The frame is first cut to where any class's colour occurs (one `inRange` against the box holding every
class's range); each class then segments only its own range mask's bounding box grown by the morphology's
reach. Outside those the mask is empty and stays empty, so the detections are the full-frame ones pixel for
pixel, and a class with nothing in range costs one small `inRange` and one `boundingRect`.
"""

from __future__ import annotations

from dataclasses import dataclass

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
        # opening reads open_px // 2 round a pixel and never grows the mask; closing grows it by close_px // 2 and
        # reads that far again: beyond this margin round the range mask's bounding box the cleaned mask is empty
        self._reach = self.config.open_px // 2 + 2 * (self.config.close_px // 2) + 1
        # the box in HSV holding every class's range: a pixel outside it is in no class
        objects = self.table.objects
        self._any_lo = (0, min(o.saturation[0] for o in objects), min(o.value[0] for o in objects))
        self._any_hi = (179, max(o.saturation[1] for o in objects), max(o.value[1] for o in objects))

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.table.names

    def detect(self, color_rgb: np.ndarray) -> list[Detection]:
        check_rgb_frame(color_rgb)
        hsv = cv2.cvtColor(color_rgb, cv2.COLOR_RGB2HSV)
        x0, y0, x1, y1 = self._region(cv2.inRange(hsv, self._any_lo, self._any_hi))
        if x1 <= x0:
            return []
        # min areas are given at the reference width; area grows with the square of resolution
        area_scale = (color_rgb.shape[1] / self.table.min_area_reference_width_px) ** 2
        crop, frame = hsv[y0:y1, x0:x1], _Frame((x0, y0), hsv.shape[:2])
        detections: list[Detection] = []
        for obj in self.table.objects:
            detections.extend(self._detect_class(crop, obj, obj.min_area_px * area_scale, frame))
        return detections

    def segment(self, hsv: np.ndarray, obj: ObjectClass) -> np.ndarray:
        """The cleaned uint8 mask of one class in an OpenCV HSV image."""
        return self._clean(hsv_mask(hsv, obj))

    def _clean(self, mask: np.ndarray) -> np.ndarray:
        if self._open is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        if self._close is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close)
        return mask

    def _detect_class(self, hsv: np.ndarray, obj: ObjectClass, min_area: float, frame: _Frame) -> list[Detection]:
        """Detections of one class in `hsv`, a crop of the frame described by `frame`."""
        in_range = hsv_mask(hsv, obj)
        x0, y0, x1, y1 = self._region(in_range)
        if x1 <= x0:
            return []
        cleaned = self._clean(in_range[y0:y1, x0:x1])
        _, labels, stats, centroids = cv2.connectedComponentsWithStats(cleaned, connectivity=8)
        areas = stats[1:, cv2.CC_STAT_AREA]
        keep = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= min_area]
        crop = frame.shifted(x0, y0)
        return [self._detection(obj.name, i, labels, stats[i], centroids[i], crop) for i in keep[: obj.max_instances]]

    def _region(self, in_range: np.ndarray) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) of `in_range` outside which the cleaned mask is empty; x1 <= x0 when nothing is in range."""
        x, y, w, h = cv2.boundingRect(in_range)
        if w == 0:
            return 0, 0, 0, 0
        rows, cols = in_range.shape
        r = self._reach
        # even origins keep the labelling's 2×2 block grid where it is on the full frame (same label order)
        x0, y0 = max(0, x - r) & ~1, max(0, y - r) & ~1
        return x0, y0, min(cols, x + w + r), min(rows, y + h + r)

    def _detection(
        self, name: str, label: int, labels: np.ndarray, stat: np.ndarray, centroid: np.ndarray, crop: _Frame
    ) -> Detection:
        """One component of `labels`, the labelling of a crop at `crop.origin` in the frame."""
        (ox, oy), (rows, cols) = crop.origin, crop.shape
        x_in, y_in, w, h, area = (int(v) for v in stat[:5])  # x_in, y_in: in the crop
        x, y = x_in + ox, y_in + oy
        mask = None
        if self.config.masks:
            mask = np.zeros(crop.shape, dtype=bool)
            mask[y : y + h, x : x + w] = labels[y_in : y_in + h, x_in : x_in + w] == label
        truncated = x == 0 or y == 0 or x + w == cols or y + h == rows
        # the centroid is (pixel-coordinate sum) / area: recover the crop's integer sums, shift them to the
        # frame and divide again, so that the centre is exactly what a full-frame labelling gives
        u = (round(centroid[0] * area) + ox * area) / area
        v = (round(centroid[1] * area) + oy * area) / area
        # segmentation has no confidence of its own: every kept component scores 1
        return Detection(
            class_name=name,
            score=1.0,
            box=(float(x), float(y), float(w), float(h)),
            centre=(u, v),
            mask=mask,
            truncated=truncated,
        )


@dataclass(frozen=True, slots=True)
class _Frame:
    """Where a crop lies: its top-left pixel in the frame, and the frame's (rows, cols)."""

    origin: tuple[int, int]
    shape: tuple[int, int]

    def shifted(self, dx: int, dy: int) -> _Frame:
        return _Frame((self.origin[0] + dx, self.origin[1] + dy), self.shape)
