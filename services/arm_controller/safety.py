"""Safety: the stop latch, jerk-limited stop ramps, and the limiter every command passes before a driver.

`CommandLimiter` is where the per-step clamp (LeRobot's `max_relative_target`) and the joint-limit clip live:
no caller can send around it. `StopRamp` brakes a commanded state to rest within the planning limits
(`ApproachPlanner.stop`). `SafetyMonitor` keeps which sources hold a stop and whether any is safety-level.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from common.messages import OperatorStop
from common.time import NS_PER_S
from services.arm_controller.planning import ApproachPlanner
from services.arm_controller.trajectory import PlannedTrajectory

# Finite differences over a gap longer than this many nominal periods say nothing about the current velocity.
VELOCITY_WINDOW_PERIODS = 3.0


class CommandLimiter:
    """Clips joint targets into [lower, upper] (less a margin) and each step to ±max_step of the last command."""

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        max_step_rad: float,
        *,
        margin_rad: float = 0.0,
        gripper_max_m: float = 0.08,
        gripper_max_step_m: float = 0.002,
        period_s: float = 0.005,
    ) -> None:
        self.lower = np.asarray(lower, dtype=float) + margin_rad
        self.upper = np.asarray(upper, dtype=float) - margin_rad
        if np.any(self.lower > self.upper):
            raise ValueError(f"joint limits [{lower}, {upper}] are narrower than twice the margin {margin_rad} rad")
        self.max_step_rad = max_step_rad
        self.gripper_max_m = gripper_max_m
        self.gripper_max_step_m = gripper_max_step_m
        self._window_ns = VELOCITY_WINDOW_PERIODS * period_s * NS_PER_S
        self.last_q: np.ndarray | None = None
        self.last_gripper: float | None = None
        self.last_t_ns = 0
        self._prev: tuple[np.ndarray, int] | None = None
        self.clamped = 0  # commands the per-step clamp changed
        self.clipped = 0  # targets the joint-limit clip changed

    @property
    def seeded(self) -> bool:
        return self.last_q is not None

    def reseed(self, q: np.ndarray, gripper_m: float | None, now_ns: int) -> None:
        """Start the step clamp from a measured pose (no command was sent since it was last valid)."""
        self.last_q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        self.last_gripper = None if gripper_m is None else self._clip_gripper(gripper_m)
        self.last_t_ns = now_ns
        self._prev = None

    def limit(self, q: np.ndarray, gripper_m: float | None, now_ns: int) -> tuple[np.ndarray, float | None]:
        """The command actually sent for target (q, gripper): clipped, step-clamped, and remembered."""
        if self.last_q is None:
            raise RuntimeError("CommandLimiter.limit() before reseed(): no pose to clamp the first step against")
        # ndarray methods and plain comparisons, not np.clip / np.any / np.allclose: the same operations without
        # their dispatch, which cost more than the arithmetic on six joints at the control rate
        raw = np.asarray(q, dtype=float)
        target = raw.clip(self.lower, self.upper)
        if (target != raw).any():
            self.clipped += 1
        step = (target - self.last_q).clip(-self.max_step_rad, self.max_step_rad)
        out = (self.last_q + step).clip(self.lower, self.upper)
        # np.isclose(out, target, rtol=0, atol=1e-12) elementwise: within atol, or equal (±inf); never for NaN
        if not ((np.abs(out - target) <= 1e-12) | (out == target)).all():
            self.clamped += 1
        if not np.isfinite(out).all():
            raise ValueError(f"non-finite joint command {out}: refused")
        g = None
        if gripper_m is not None:
            g = self._clip_gripper(gripper_m)
            if self.last_gripper is not None:
                dg = self.gripper_max_step_m
                g = min(self.last_gripper + dg, max(self.last_gripper - dg, g))
            self.last_gripper = g
        self._prev = (self.last_q, self.last_t_ns)
        self.last_q, self.last_t_ns = out, now_ns
        return out.copy(), g

    def velocity(self) -> np.ndarray:
        """The commanded joint velocity from the last two commands (zero when they are too far apart)."""
        if self.last_q is None or self._prev is None:
            return np.zeros(len(self.lower))
        q_prev, t_prev = self._prev
        dt_ns = self.last_t_ns - t_prev
        if dt_ns <= 0 or dt_ns > self._window_ns:
            return np.zeros(len(self.lower))
        return (self.last_q - q_prev) / (dt_ns / NS_PER_S)

    def _clip_gripper(self, g: float) -> float:
        return min(self.gripper_max_m, max(0.0, float(g)))


class StopRamp:
    """Jerk-limited braking from a commanded state to rest, sampled on event time from `t0_ns`."""

    def __init__(self, trajectory: PlannedTrajectory, t0_ns: int) -> None:
        self.trajectory = trajectory
        self.t0_ns = t0_ns

    @classmethod
    def plan(
        cls, planner: ApproachPlanner, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray | None, t0_ns: int
    ) -> StopRamp:
        """A stop from (q, dq, ddq); an acceleration beyond a_max is taken as a_max so braking starts at once."""
        a_max = np.asarray(planner.limits.a_max)
        ddq0 = np.zeros_like(q) if ddq is None else np.clip(ddq, -a_max, a_max)
        return cls(planner.stop(q, dq, ddq0), t0_ns)

    def at(self, now_ns: int) -> tuple[np.ndarray, bool]:
        """(q, done) at event time now_ns."""
        t = (now_ns - self.t0_ns) / NS_PER_S
        return self.trajectory.at(t)[0], t >= self.trajectory.duration


@dataclass(frozen=True)
class StopChange:
    """What an OperatorStop changed: a stop engaged (or escalated to an e-stop), or every stop released."""

    kind: Literal["engaged", "escalated", "released"]
    estop: bool  # engaged/escalated: the stop is safety-level; released: an e-stop was active (resume needed)
    reason: str


class SafetyMonitor:
    """The stop latch: active stops by source. A stop is released when every source that set it released it."""

    def __init__(self, estop_sources: Iterable[str]) -> None:
        self._estop_sources = frozenset(estop_sources)
        self._active: dict[str, str] = {}
        self._estop_latched = False

    @property
    def active(self) -> bool:
        return bool(self._active)

    @property
    def estop(self) -> bool:
        return any(s in self._estop_sources for s in self._active)

    def reason(self) -> str:
        return "; ".join(_describe(s, r, s in self._estop_sources) for s, r in sorted(self._active.items()))

    def on_stop(self, msg: OperatorStop) -> StopChange | None:
        """Apply one OperatorStop; None when it changes nothing (a repeat, or a release while others hold)."""
        if msg.active:
            was_active, was_estop = self.active, self.estop
            self._active[msg.source] = msg.reason
            if msg.source in self._estop_sources:
                self._estop_latched = True
            if not was_active:
                return StopChange("engaged", self.estop, _describe(msg.source, msg.reason, self.estop))
            if self.estop and not was_estop:
                return StopChange("escalated", True, _describe(msg.source, msg.reason, True))
            return None
        self._active.pop(msg.source, None)
        if self._active:
            return None
        estop, self._estop_latched = self._estop_latched, False
        return StopChange("released", estop, f"stop released by {msg.source!r}")


def _describe(source: str, reason: str, estop: bool) -> str:
    kind = "safety stop (e-stop)" if estop else "operator stop"
    return f"{kind} from {source!r}" + (f": {reason}" if reason else "")
