"""Synthetic overhead RGB-D frames of the task objects, drawn with OpenCV, for tests and benchmarks.

Objects are flat top-down footprints (rotated rectangles for boxes, discs for cylinders standing up) in
their table colours over the table colour, with aligned Z16 depth: the table plane at `table_depth_m`,
each object's top at its own depth, Gaussian colour and depth noise and random depth holes.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.perception.geometry import Intrinsics
from services.perception.objects import ObjectTable

_SHIFT = 4  # OpenCV fixed-point bits for sub-pixel drawing


@dataclass(frozen=True, slots=True)
class PlacedObject:
    """An object in the image: centre (u, v) and footprint (w, h) in pixels; `depth_m` is its top's Z."""

    name: str
    centre_px: tuple[float, float]
    size_px: tuple[float, float]
    depth_m: float
    angle_deg: float = 0.0


def draw_footprint(image: np.ndarray, obj: PlacedObject, shape: str, value: tuple | int, aa: bool) -> None:
    """Fills an object's footprint into image (colour or depth) in place."""
    line = cv2.LINE_AA if aa else cv2.LINE_8
    scale = 1 << _SHIFT
    if shape == "cylinder":
        centre = (round(obj.centre_px[0] * scale), round(obj.centre_px[1] * scale))
        radius = round(obj.size_px[0] / 2 * scale)
        cv2.circle(image, centre, radius, value, thickness=-1, lineType=line, shift=_SHIFT)
        return
    corners = cv2.boxPoints((obj.centre_px, obj.size_px, obj.angle_deg))
    cv2.fillPoly(image, [np.round(corners * scale).astype(np.int32)], value, lineType=line, shift=_SHIFT)


def render_scene(
    table: ObjectTable,
    objects: list[PlacedObject],
    size_hw: tuple[int, int] = (480, 640),
    table_depth_m: float = 0.8,
    noise_sigma: float = 6.0,
    hole_frac: float = 0.02,
    depth_scale: float = 0.001,
    rng: np.random.Generator | None = None,
    antialias: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """RGB (H, W, 3) uint8 and aligned depth (H, W) uint16 of `objects` on the table; later objects on top."""
    rng = rng or np.random.default_rng(0)
    rgb = np.empty((*size_hw, 3), dtype=np.uint8)
    rgb[:] = table.table_rgb
    depth = np.full(size_hw, table_depth_m / depth_scale, dtype=np.float32)
    for obj in objects:
        cls = table.get(obj.name)
        draw_footprint(rgb, obj, cls.shape, tuple(int(c) for c in cls.rgb), antialias)
        draw_footprint(depth, obj, cls.shape, float(obj.depth_m / depth_scale), False)
    if noise_sigma > 0:
        noisy = rgb + rng.normal(0.0, noise_sigma, rgb.shape).astype(np.float32)
        rgb = np.clip(noisy, 0, 255).astype(np.uint8)
    depth += rng.normal(0.0, 0.002 / depth_scale, depth.shape).astype(np.float32)
    depth_u16 = np.clip(np.round(depth), 0, 65535).astype(np.uint16)
    depth_u16[rng.random(size_hw) < hole_frac] = 0
    return rgb, depth_u16


def footprint_px(table: ObjectTable, name: str, depth_m: float, intr: Intrinsics) -> tuple[float, float]:
    """An object's top-down footprint in pixels at depth Z, from its size in the table."""
    sx, sy, _ = table.get(name).size_m
    return sx * intr.fx / depth_m, sy * intr.fy / depth_m


def task_scene(table: ObjectTable, intr: Intrinsics, table_depth_m: float = 0.8) -> list[PlacedObject]:
    """Every task object standing on the table: blocks, cup, rack with two tubes in it, one tube apart."""
    layout = [
        ("red_block", (120, 120), 10.0),
        ("green_block", (220, 110), 35.0),
        ("blue_block", (140, 330), 0.0),
        ("pink_cup", (330, 240), 0.0),
        ("tube_rack", (500, 360), 0.0),
        ("test_tube", (470, 360), 0.0),
        ("test_tube", (530, 360), 0.0),
        ("test_tube", (520, 110), 0.0),
    ]
    placed = []
    for name, (u, v), angle in layout:
        top = table_depth_m - table.get(name).size_m[2]
        size = footprint_px(table, name, top, intr)
        placed.append(PlacedObject(name, (u * intr.width / 640, v * intr.height / 480), size, top, angle))
    return placed
