"""Rate-limited second-order position servos for arm joints and the parallel gripper (dt-stepped, no clock)."""

from __future__ import annotations

import math

import numba
import numpy as np

from common.validation import all_finite
from sim.world.config import GRIPPER_MAX_M, ServoConfig

SETTLE_RAD = 1e-9
SETTLE_RAD_S = 1e-6


class JointServo:
    """Joint positions that follow a target under per-joint speed and acceleration bounds.

    Each substep asks for the speed min(v_max, v_stop, gain·|e|) towards the target, v_stop being the
    fastest speed that can still brake to a stop at the target (≈ √(2·a_max·|e|)), and changes the velocity
    by at most a_max·h.
    Targets are clamped into the joint limits; `clamped` names the joints whose last target was outside them.
    """

    def __init__(self, config: ServoConfig, lower: np.ndarray, upper: np.ndarray, q0: np.ndarray) -> None:
        self._v_max = np.asarray(config.v_max, dtype=float)
        self._a_max = np.asarray(config.a_max, dtype=float)
        self._two_a = 2.0 * self._a_max
        self._gain = config.gain_per_s
        self._max_h = config.max_substep_s
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.q = np.clip(np.asarray(q0, dtype=float), self.lower, self.upper)
        self.dq = np.zeros_like(self.q)
        self.target = self.q.copy()
        self.clamped: tuple[int, ...] = ()

    def set_target(self, q_target: np.ndarray) -> None:
        q_target = np.asarray(q_target, dtype=float)
        if q_target.shape != self.q.shape or not all_finite(q_target):
            raise ValueError(f"joint target must be {self.q.size} finite angles (rad), got {q_target!r}")
        self.target = np.minimum(np.maximum(q_target, self.lower), self.upper)
        outside = self.target != q_target
        self.clamped = tuple(int(j) for j in np.flatnonzero(outside)) if any(outside.tolist()) else ()

    def hold(self) -> None:
        """Make the current position the target (the servo then brakes to a stop there)."""
        self.target = self.q.copy()
        self.clamped = ()

    @property
    def at_rest(self) -> bool:
        """At the target with zero speed (exactly: see the snap in `_substep`)."""
        return self.q.tolist() == self.target.tolist() and not any(self.dq.tolist())

    def step(self, dt: float) -> None:
        if self.at_rest:
            return
        n = max(1, math.ceil(dt / self._max_h - 1e-9))
        # new arrays each step (the arms detect motion by `q` being a new array that differs)
        self.q, self.dq = self.q.copy(), self.dq.copy()
        _substeps(self.q, self.dq, self.target, self._v_max, self._a_max, self._two_a, self._gain, dt / n, n)

    @property
    def tracking_error(self) -> np.ndarray:
        return self.target - self.q


class GripperServo:
    """Gripper opening (m) moving at a bounded speed towards its target, within [stop, 0.08].

    `stop` is the width of a grasped object: the fingers close on it and go no further.
    """

    def __init__(self, speed_m_s: float, opening_m: float) -> None:
        self._speed = speed_m_s
        self.opening = float(np.clip(opening_m, 0.0, GRIPPER_MAX_M))
        self.target = self.opening
        self.stop = 0.0

    def set_target(self, opening_m: float) -> None:
        if not math.isfinite(opening_m):
            raise ValueError(f"gripper target must be a finite opening (m), got {opening_m!r}")
        self.target = min(max(float(opening_m), 0.0), GRIPPER_MAX_M)

    def set_stop(self, width_m: float | None) -> None:
        self.stop = 0.0 if width_m is None else float(np.clip(width_m, 0.0, GRIPPER_MAX_M))
        self.opening = max(self.opening, self.stop)

    def step(self, dt: float) -> None:
        reach = self._speed * dt
        move = min(max(self.target - self.opening, -reach), reach)
        self.opening = min(max(self.opening + move, self.stop), GRIPPER_MAX_M)


@numba.njit(cache=True, nogil=True)
def _substeps(q, dq, target, v_max, a_max, two_a, gain, h, n):  # pragma: no cover - compiled
    """`n` substeps of length h, in place. Per joint, each asks for the speed min(v_max, v_stop, gain·|e|)
    towards the target and changes the velocity by at most a_max·h; a joint within rounding of its target
    and at rest is snapped onto it, so a resting arm's pose (and image) stops changing."""
    for _ in range(n):
        for j in range(q.shape[0]):
            e = target[j] - q[j]
            distance = abs(e)
            dv_max = a_max[j] * h
            half = 0.5 * dv_max
            # fastest speed that still stops at the target braking at a_max in steps of h: v²/2a + v·h/2 = |e|
            stop = np.sqrt(half * half + two_a[j] * distance) - half
            speed = min(min(v_max[j], stop), gain * distance)
            dv = min(max(math.copysign(speed, e) - dq[j], -dv_max), dv_max)
            dq[j] = dq[j] + dv
            q[j] = q[j] + dq[j] * h
        # settle exactly once within rounding of the target
        closest = np.inf
        for j in range(q.shape[0]):
            closest = min(closest, abs(target[j] - q[j]))
        if closest < SETTLE_RAD:
            for j in range(q.shape[0]):
                if abs(target[j] - q[j]) < SETTLE_RAD and abs(dq[j]) < SETTLE_RAD_S:
                    q[j] = target[j]
                    dq[j] = 0.0
