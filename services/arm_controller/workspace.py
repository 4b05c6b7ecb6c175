"""Regions the arm's points must stay in (workspace box, table plane) or out of (the arm's own base column)."""

import math

import msgspec
import numpy as np

# Points exactly on a boundary (a TCP set down on the mounting plane) count as inside, up to rounding.
BOUNDARY_TOLERANCE_M = 1e-9


def _check_interval(name: str, lo: float, hi: float) -> None:
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} must be a finite interval with min < max, got [{lo}, {hi}]")


class WorkspaceBox(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Axis-aligned box in a pair's base frame (m) that the TCP must stay inside."""

    x_min: float = 0.05
    x_max: float = 0.55
    y_min: float = -0.45
    y_max: float = 0.45
    z_min: float = 0.0
    z_max: float = 0.60

    def __post_init__(self) -> None:
        _check_interval("workspace x", self.x_min, self.x_max)
        _check_interval("workspace y", self.y_min, self.y_max)
        _check_interval("workspace z", self.z_min, self.z_max)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point (rows of a …×3 array) lies inside the box."""
        lo = np.array([self.x_min, self.y_min, self.z_min]) - BOUNDARY_TOLERANCE_M
        hi = np.array([self.x_max, self.y_max, self.z_max]) + BOUNDARY_TOLERANCE_M
        return np.all((points >= lo) & (points <= hi), axis=-1)

    def violation(self, p: np.ndarray) -> str | None:
        """Why point `p` lies outside the box, or None when inside."""
        for axis, v, lo, hi in (
            ("x", p[0], self.x_min, self.x_max),
            ("y", p[1], self.y_min, self.y_max),
            ("z", p[2], self.z_min, self.z_max),
        ):
            if not lo - BOUNDARY_TOLERANCE_M <= v <= hi + BOUNDARY_TOLERANCE_M:
                return f"{axis} = {v:.4f} m is outside the workspace box [{lo:.3f}, {hi:.3f}]"
        return None


class BaseKeepOut(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The arm's own mounting plane and base column, which its distal points must stay clear of (m)."""

    mount_z: float = 0.0
    column_radius: float = 0.07
    column_top: float = 0.17

    def __post_init__(self) -> None:
        if not (math.isfinite(self.column_radius) and self.column_radius >= 0.0):
            raise ValueError(f"base column radius must be finite and ≥ 0, got {self.column_radius}")
        _check_interval("base column height", self.mount_z, self.column_top)

    def clear(self, points: np.ndarray) -> np.ndarray:
        """Whether each point (rows of a …×3 array) is above the mount and outside the column."""
        above = points[..., 2] >= self.mount_z - BOUNDARY_TOLERANCE_M
        outside = (points[..., 2] >= self.column_top) | (np.hypot(points[..., 0], points[..., 1]) >= self.column_radius)
        return above & outside

    def violation(self, points: np.ndarray, names: tuple[str, ...]) -> str | None:
        """Why one of `points` (k×3, labelled by `names`) is below the mount or inside the column, else None."""
        for name, p in zip(names, points, strict=True):
            if p[2] < self.mount_z - BOUNDARY_TOLERANCE_M:
                return f"{name} at z = {p[2]:.4f} m is below the arm's mounting plane z = {self.mount_z:.3f}"
            if p[2] < self.column_top and math.hypot(p[0], p[1]) < self.column_radius:
                return (
                    f"{name} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is inside the base column "
                    f"(radius {self.column_radius:.3f}, top {self.column_top:.3f})"
                )
        return None
