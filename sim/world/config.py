"""The world's configuration (sim/config/world.toml): table, slave-arm placements, servo models."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import msgspec

from sim.config import WORLD_TOML, load_sim_config

Pair = Literal["left", "right"]
PAIRS: tuple[Pair, ...] = ("left", "right")
N_JOINTS = 6
GRIPPER_MAX_M = 0.08  # PiPER gripper stroke (REFERENCE.md §Arms)


def _interval(name: str, bounds: tuple[float, float]) -> None:
    lo, hi = bounds
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} must be a finite interval [min, max] with min < max, got {list(bounds)}")


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")


class TableConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Extent of the table top (m, world frame); the top is the plane z = 0."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]

    def __post_init__(self) -> None:
        _interval("table x_m", self.x_m)
        _interval("table y_m", self.y_m)


class PairPlacement(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Where a pair's slave base stands on the table: position (m) and turn about z (deg, 0 = facing +x)."""

    base_xyz_m: tuple[float, float, float]
    base_yaw_deg: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (*self.base_xyz_m, self.base_yaw_deg)):
            raise ValueError(f"pair placement must be finite, got {self.base_xyz_m}, yaw {self.base_yaw_deg}")


class ServoConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Per-joint speed (rad/s) and acceleration (rad/s²) bounds, loop gain (1/s), tracking bound (rad)."""

    v_max: tuple[float, ...]
    a_max: tuple[float, ...]
    gain_per_s: float
    tracking_bound_rad: float
    gripper_speed_m_s: float
    max_substep_s: float

    def __post_init__(self) -> None:
        for name, values in (("v_max", self.v_max), ("a_max", self.a_max)):
            if len(values) != N_JOINTS:
                raise ValueError(f"servo {name} has {len(values)} values, need one per joint ({N_JOINTS})")
            for j, v in enumerate(values, start=1):
                _positive(f"servo {name} of j{j}", v)
        for name in ("gain_per_s", "tracking_bound_rad", "gripper_speed_m_s", "max_substep_s"):
            _positive(f"servo {name}", getattr(self, name))
        if self.gain_per_s * self.max_substep_s >= 1.0:
            raise ValueError(
                f"servo gain_per_s × max_substep_s = {self.gain_per_s * self.max_substep_s:.2f} must be < 1 "
                "for a stable position loop; lower the gain or the substep"
            )


class MasterServoConfig(ServoConfig, frozen=True, forbid_unknown_fields=True):
    """A master's servo (used in motion-output mode) and how long a mode switch takes (s)."""

    mode_switch_s: float

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.mode_switch_s) and self.mode_switch_s >= 0.0):
            raise ValueError(f"master mode_switch_s must be finite and ≥ 0, got {self.mode_switch_s}")


class WorldConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Table, slave bases of both pairs, servo models, and the pose every arm starts in."""

    home_q: tuple[float, ...]
    home_gripper_m: float
    table: TableConfig
    pairs: dict[str, PairPlacement]
    slave: ServoConfig
    master: MasterServoConfig

    def __post_init__(self) -> None:
        if sorted(self.pairs) != sorted(PAIRS):
            raise ValueError(f"world pairs must be exactly {list(PAIRS)}, got {sorted(self.pairs)}")
        if len(self.home_q) != N_JOINTS or not all(math.isfinite(v) for v in self.home_q):
            raise ValueError(f"home_q must be {N_JOINTS} finite joint angles (rad), got {list(self.home_q)}")
        if not 0.0 <= self.home_gripper_m <= GRIPPER_MAX_M:
            raise ValueError(f"home_gripper_m must be in [0, {GRIPPER_MAX_M}] m, got {self.home_gripper_m}")


def load_world_config(path: str | Path | None = None, overrides: list[str] | None = None) -> WorldConfig:
    """The world configuration from `path` (default: sim/config/world.toml) with `a.b=value` overrides."""
    return load_sim_config(WORLD_TOML, WorldConfig, path, overrides)
