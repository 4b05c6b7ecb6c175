"""The detector interface: RGB image in, detections in pixel coordinates out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Detection:
    """One detected object in the colour image.

    box is (x, y, w, h) in pixels, clipped to the image; centre is the (u, v) pixel to localize (the mask's
    centroid when there is a mask, else the box centre); mask, when present, is a boolean image of the
    frame's size; truncated means the object touches the image border, so part of it may be out of view.
    """

    class_name: str
    score: float
    box: tuple[float, float, float, float]
    centre: tuple[float, float]
    mask: np.ndarray | None = None
    truncated: bool = False


class Detector(ABC):
    """Finds task objects in one RGB frame (H, W, 3, uint8)."""

    name: str

    @abstractmethod
    def detect(self, color_rgb: np.ndarray) -> list[Detection]:
        """Detections in the frame, grouped by class, best first within a class."""

    @property
    @abstractmethod
    def class_names(self) -> tuple[str, ...]:
        """The classes this detector can report."""


def check_rgb_frame(color_rgb: np.ndarray) -> None:
    """Refuses anything but an (H, W, 3) uint8 image."""
    if color_rgb.ndim != 3 or color_rgb.shape[2] != 3 or color_rgb.dtype != np.uint8:
        raise ValueError(f"colour frame must be (H, W, 3) uint8 RGB, got shape {color_rgb.shape} {color_rgb.dtype}")
