"""Rendered frames as `RgbdFrame` messages and back, through the project's one image codec (common.images)."""

from __future__ import annotations

import numpy as np

from common.images import decode_rgbd, encode_rgbd
from common.messages import RgbdFrame
from sim.camera.rgbd import RgbdCamera


def to_rgbd_frame(
    camera: RgbdCamera,
    color_rgb: np.ndarray,
    depth_u16: np.ndarray,
    *,
    t_ns: int,
    seq: int = 0,
    color_format: str = "jpeg",
) -> RgbdFrame:
    """An RgbdFrame of a rendered frame: colour as JPEG (quality 90; or PNG / raw RGB8), depth as PNG16."""
    c = camera.config
    if color_rgb.shape != (c.height, c.width, 3) or color_rgb.dtype != np.uint8:
        raise ValueError(
            f"colour frame must be uint8 {c.height}×{c.width}×3 for camera {c.camera_id!r}, "
            f"got {color_rgb.dtype} {color_rgb.shape}"
        )
    return encode_rgbd(
        t_ns, c.camera_id, color_rgb, depth_u16, camera.depth_scale, camera.intrinsics,
        color_format=color_format, seq=seq,
    )  # fmt: skip


def frame_arrays(frame: RgbdFrame) -> tuple[np.ndarray, np.ndarray]:
    """(colour RGB uint8 H×W×3, depth uint16 H×W) of an RgbdFrame."""
    return decode_rgbd(frame)
