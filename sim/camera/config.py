"""The overhead camera's configuration (sim/config/camera.toml)."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec

from sim.config import CAMERA_TOML, load_sim_config

Vec3 = tuple[float, float, float]


class ShadingConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Lambert shading, fixed-pattern colour noise and the block-resolution pass for arm links."""

    light: Vec3
    ambient: float
    diffuse: float
    noise_rgb: float
    seed: int
    background_rgb: tuple[int, int, int]
    capsule_downsample: int

    def __post_init__(self) -> None:
        if math.hypot(*self.light) == 0.0:
            raise ValueError("shading light must be a non-zero direction")
        if not (self.ambient >= 0.0 and self.diffuse >= 0.0 and self.ambient + self.diffuse <= 1.0):
            raise ValueError(f"shading needs ambient, diffuse ≥ 0 with a sum ≤ 1, got {self.ambient}, {self.diffuse}")
        if self.noise_rgb < 0.0:
            raise ValueError(f"shading noise_rgb must be ≥ 0, got {self.noise_rgb}")
        if self.capsule_downsample not in (1, 2, 4):
            raise ValueError(f"shading capsule_downsample must be 1, 2 or 4, got {self.capsule_downsample}")


class CameraConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Pinhole intrinsics (px), depth scale (m per unit), rate (Hz) and pose (world frame, m)."""

    camera_id: str
    rate_hz: float
    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    depth_scale: float
    position_m: Vec3
    look_at_m: Vec3
    image_up: Vec3
    shading: ShadingConfig

    def __post_init__(self) -> None:
        ds = self.shading.capsule_downsample
        if self.width <= 0 or self.height <= 0 or self.width % ds or self.height % ds:
            raise ValueError(
                f"camera size {self.width}×{self.height} must be positive and divisible by capsule_downsample {ds}"
            )
        for name in ("fx", "fy", "rate_hz", "depth_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"camera {name} must be finite and > 0, got {value}")
        view = [b - a for a, b in zip(self.position_m, self.look_at_m, strict=True)]
        if math.hypot(*view) == 0.0:
            raise ValueError("camera look_at_m must differ from position_m")
        cross = (
            view[1] * self.image_up[2] - view[2] * self.image_up[1],
            view[2] * self.image_up[0] - view[0] * self.image_up[2],
            view[0] * self.image_up[1] - view[1] * self.image_up[0],
        )
        if math.hypot(*cross) < 1e-9:
            raise ValueError(f"camera image_up {list(self.image_up)} must not be parallel to the viewing direction")


def load_camera_config(path: str | Path | None = None, overrides: list[str] | None = None) -> CameraConfig:
    """The camera configuration from `path` (default: sim/config/camera.toml) with `a.b=value` overrides."""
    return load_sim_config(CAMERA_TOML, CameraConfig, path, overrides)
