"""Manual relay of one pair: master joint frames → slave targets, with calibration, alignment guard and ramp-in.

Pure logic on joint vectors and event time; the per-step clamp and joint-limit clip are applied after it by
`safety.CommandLimiter`, where every command passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.time import NS_PER_S


@dataclass(frozen=True)
class PairCalibration:
    """slave = sign·master + offset per joint; slave gripper = scale·handle + offset, clamped to [0, max]."""

    signs: np.ndarray
    offsets: np.ndarray
    gripper_scale: float = 1.0
    gripper_offset_m: float = 0.0
    gripper_max_m: float = 0.08

    @classmethod
    def identity(cls, n: int = 6, gripper_max_m: float = 0.08) -> PairCalibration:
        return cls(np.ones(n), np.zeros(n), gripper_max_m=gripper_max_m)

    def to_slave(self, q_master: np.ndarray) -> np.ndarray:
        return self.signs * q_master + self.offsets

    def to_master(self, q_slave: np.ndarray) -> np.ndarray:
        return (q_slave - self.offsets) * self.signs  # signs are ±1, their own inverse

    def gripper(self, handle_m: float) -> float | None:
        """The slave gripper opening for a master handle reading; None (no gripper command: the slave's gripper
        holds) when the reading is not a number, as a PiPER reports before its first gripper frame."""
        if not math.isfinite(handle_m):
            return None
        return min(self.gripper_max_m, max(0.0, self.gripper_scale * handle_m + self.gripper_offset_m))


@dataclass(frozen=True)
class JointGap:
    """The largest master–slave joint gap: which joint (1-based) and how far (rad)."""

    joint: int
    rad: float

    def text(self) -> str:
        return f"{self.rad:.3f} rad on j{self.joint}"


class ManualRelay:
    """Maps master frames to slave targets; engages only when aligned, then ramps in over `ramp_s`."""

    def __init__(self, calibration: PairCalibration, align_threshold_rad: float, ramp_s: float) -> None:
        self.calibration = calibration
        self.align_threshold_rad = align_threshold_rad
        self.ramp_s = ramp_s
        self._ramp_from: tuple[np.ndarray, float | None] | None = None
        self._ramp_t0_ns = 0

    def target(self, q_master: np.ndarray, handle_m: float) -> tuple[np.ndarray, float | None]:
        """The slave target (joints, gripper opening) for one master frame."""
        return self.calibration.to_slave(q_master), self.calibration.gripper(handle_m)

    def gap(self, q_master: np.ndarray, q_slave: np.ndarray) -> JointGap:
        d = np.abs(self.calibration.to_slave(q_master) - q_slave)
        j = int(np.argmax(d))
        return JointGap(j + 1, float(d[j]))

    def aligned(self, gap: JointGap) -> bool:
        return gap.rad <= self.align_threshold_rad

    @property
    def ramping(self) -> bool:
        return self._ramp_from is not None

    def start_ramp(self, q_hold: np.ndarray, gripper_hold: float | None, now_ns: int) -> None:
        """Begin blending from the slave's hold pose into the master's mapped pose."""
        self._ramp_from = (np.array(q_hold, dtype=float), gripper_hold)
        self._ramp_t0_ns = now_ns

    def cancel_ramp(self) -> None:
        self._ramp_from = None

    def ramp_target(self, q_master: np.ndarray, handle_m: float, now_ns: int) -> tuple[np.ndarray, float | None, bool]:
        """(slave joints, gripper, done): hold + α·(mapped master − hold), α rising linearly 0 → 1 over ramp_s;
        the gripper holds while the handle has no reading."""
        if self._ramp_from is None:
            raise RuntimeError("ramp_target() without start_ramp()")
        q_hold, g_hold = self._ramp_from
        q_goal, g_goal = self.target(q_master, handle_m)
        alpha = min(1.0, (now_ns - self._ramp_t0_ns) / (self.ramp_s * NS_PER_S))
        q = q_hold + alpha * (q_goal - q_hold)
        if g_goal is None:
            g = g_hold
        else:
            g_from = g_goal if g_hold is None else g_hold
            g = g_from + alpha * (g_goal - g_from)
        done = alpha >= 1.0
        if done:
            self._ramp_from = None
        return q, g, done
