"""The task camera for the operator view: an RgbdFrame's colour as a JPEG no wider than `max_width`."""

from __future__ import annotations

import cv2
import numpy as np

from common.images import ImageDecodeError, decode_jpeg, encode_jpeg
from common.messages import RgbdFrame


def colour_rgb(frame: RgbdFrame) -> np.ndarray:
    """The frame's colour image as RGB uint8 (H, W, 3); depth is not decoded (the view does not show it)."""
    if frame.color_format == "rgb8":
        w, h = frame.width, frame.height
        if len(frame.color) != w * h * 3:
            raise ImageDecodeError(f"rgb8 colour has {len(frame.color)} bytes, need {w * h * 3} for {w}×{h}")
        return np.frombuffer(frame.color, np.uint8).reshape(h, w, 3)
    return decode_jpeg(frame.color, frame.width, frame.height)


def view_jpeg(frame: RgbdFrame, max_width: int, quality: int) -> tuple[bytes, int, int]:
    """(JPEG bytes, width, height) for the page. A JPEG that is small enough is passed on as it came."""
    if frame.color_format == "jpeg" and frame.width <= max_width:
        decode_jpeg(frame.color, frame.width, frame.height)  # refuse a corrupt payload here, not in the browser
        return frame.color, frame.width, frame.height
    rgb = colour_rgb(frame)
    h, w = rgb.shape[:2]
    if w > max_width:
        h, w = max(1, round(h * max_width / w)), max_width
        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    return encode_jpeg(rgb, quality), w, h
