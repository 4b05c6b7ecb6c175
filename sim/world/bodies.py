"""Renderable solid shapes in the world frame (m): what the overhead camera ray-casts.

Every shape except the capsule stands upright (its axis is the world z axis), which is all the task objects
need; capsules (arm links) take any direction. Shapes are frozen and hashable so a renderer can cache them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
RGB = tuple[int, int, int]
Bounds = tuple[Vec3, Vec3]


@dataclass(frozen=True, slots=True)
class TableTop:
    """The table top: the rectangle x_m × y_m of the plane z = 0."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]
    rgb: RGB


@dataclass(frozen=True, slots=True)
class Box:
    """A box with its centre at `centre`, half extents `half` along its own axes, turned by `yaw` about z."""

    centre: Vec3
    half: Vec3
    yaw: float
    rgb: RGB

    def bounds(self) -> Bounds:
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        hx = c * self.half[0] + s * self.half[1]
        hy = s * self.half[0] + c * self.half[1]
        return _around(self.centre, (hx, hy, self.half[2]))


@dataclass(frozen=True, slots=True)
class Cylinder:
    """A closed upright cylinder standing on `base` (the centre of its bottom face)."""

    base: Vec3
    radius: float
    height: float
    rgb: RGB

    def bounds(self) -> Bounds:
        return _upright(self.base, self.radius, self.height)


@dataclass(frozen=True, slots=True)
class Cup:
    """An open upright cup: outer wall `radius`, inner wall `inner_radius`, inside floor `floor` above `base`."""

    base: Vec3
    radius: float
    inner_radius: float
    height: float
    floor: float
    rgb: RGB

    def bounds(self) -> Bounds:
        return _upright(self.base, self.radius, self.height)


@dataclass(frozen=True, slots=True)
class Rack:
    """A box (centre, half extents, yaw) with blind vertical holes in its top: centres in the box's own xy."""

    centre: Vec3
    half: Vec3
    yaw: float
    holes: tuple[tuple[float, float], ...]
    hole_radius: float
    hole_depth: float
    rgb: RGB

    def bounds(self) -> Bounds:
        return Box(self.centre, self.half, self.yaw, self.rgb).bounds()


@dataclass(frozen=True, slots=True)
class Capsule:
    """All points within `radius` of the segment a–b (an arm link or a finger)."""

    a: Vec3
    b: Vec3
    radius: float
    rgb: RGB

    def bounds(self) -> Bounds:
        lo = tuple(min(p, q) - self.radius for p, q in zip(self.a, self.b, strict=True))
        hi = tuple(max(p, q) + self.radius for p, q in zip(self.a, self.b, strict=True))
        return lo, hi  # type: ignore[return-value]


Body = Box | Cylinder | Cup | Rack | Capsule


def _around(centre: Vec3, half: Vec3) -> Bounds:
    lo = (centre[0] - half[0], centre[1] - half[1], centre[2] - half[2])
    hi = (centre[0] + half[0], centre[1] + half[1], centre[2] + half[2])
    return lo, hi


def _upright(base: Vec3, radius: float, height: float) -> Bounds:
    return (base[0] - radius, base[1] - radius, base[2]), (base[0] + radius, base[1] + radius, base[2] + height)


@dataclass(frozen=True, slots=True)
class WorldState:
    """One instant of the remote site for rendering: the table, bodies that stay put, bodies in motion.

    A renderer may cache the image of `table` + `fixed` and redraw only `moving` (arm links, held objects).
    """

    t_s: float
    table: TableTop
    fixed: tuple[Body, ...]
    moving: tuple[Body, ...]
