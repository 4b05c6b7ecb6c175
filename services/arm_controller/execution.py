"""Execution of one assist approach: the planned slave trajectory and its master image, on event time.

The master follows the slave's trajectory mapped back through the pair calibration, so the operator's hand is
moved along with the slave (the paper's cue that assistance is active) and is already aligned when control
returns. A "vibrate" display cue adds a short, smooth wrist oscillation to the driven master.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.messages import AssistRequest
from common.time import NS_PER_S
from services.arm_controller.relay import PairCalibration
from services.arm_controller.trajectory import PlannedTrajectory


@dataclass(frozen=True)
class VibrateCue:
    """A·sin(2πft) on one master joint under a sin² envelope over `duration_s`: starts and ends at rest."""

    joint_index: int
    amplitude_rad: float
    frequency_hz: float
    duration_s: float
    t0_ns: int

    def offset(self, now_ns: int) -> float:
        t = (now_ns - self.t0_ns) / NS_PER_S
        if not 0.0 <= t <= self.duration_s:
            return 0.0
        envelope = math.sin(math.pi * t / self.duration_s) ** 2
        return self.amplitude_rad * envelope * math.sin(2.0 * math.pi * self.frequency_hz * t)

    def over(self, now_ns: int) -> bool:
        return (now_ns - self.t0_ns) / NS_PER_S > self.duration_s


@dataclass(frozen=True)
class ExecutionSample:
    q_slave: np.ndarray
    q_master: np.ndarray | None  # None when the master is not driven
    progress: float
    done: bool


class AssistExecution:
    """Samples the approach at event time; the trajectory's t = 0 is `t0_ns` (the last relay command's time)."""

    def __init__(
        self,
        request: AssistRequest,
        trajectory: PlannedTrajectory,
        t0_ns: int,
        calibration: PairCalibration,
        drive_master: bool,
    ) -> None:
        self.request = request
        self.trajectory = trajectory
        self.t0_ns = t0_ns
        self.calibration = calibration
        self.drive_master = drive_master
        self.cue: VibrateCue | None = None
        self.started = False  # the first trajectory command went out
        self.last_progress_ns: int | None = None
        self._last_slave: np.ndarray | None = None
        self._last_master: np.ndarray | None = None

    @property
    def episode_id(self) -> str:
        return self.request.episode_id

    def _t(self, now_ns: int) -> float:
        return (now_ns - self.t0_ns) / NS_PER_S

    def progress_at(self, now_ns: int) -> float:
        duration = self.trajectory.duration
        return 1.0 if duration <= 0.0 else min(1.0, max(0.0, self._t(now_ns) / duration))

    def sample(self, now_ns: int) -> ExecutionSample:
        t = self._t(now_ns)
        q_slave = self.trajectory.at(t)[0]
        q_master = None
        if self.drive_master:
            q_master = self.calibration.to_master(q_slave)
            if self.cue is not None:
                q_master[self.cue.joint_index] += self.cue.offset(now_ns)
                if self.cue.over(now_ns):
                    self.cue = None
        done = t >= self.trajectory.duration and self.cue is None
        return ExecutionSample(q_slave, q_master, self.progress_at(now_ns), done)

    def sent(self, q_slave: np.ndarray, q_master: np.ndarray | None) -> None:
        """Remember what was actually commanded, for the tracking check."""
        self._last_slave, self._last_master = q_slave, q_master
        self.started = True

    def state_at(self, now_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Slave (q, dq, ddq) on the trajectory at now_ns: where a stop ramp starts from."""
        return self.trajectory.at(self._t(now_ns))

    def master_state_at(self, now_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, dq, ddq = self.state_at(now_ns)
        s = self.calibration.signs
        return self.calibration.to_master(q), dq * s, ddq * s

    def tracking_error(self, q_slave: np.ndarray, q_master: np.ndarray | None, bound_rad: float) -> str | None:
        """Why the measured arms are too far from their last commands, or None."""
        arms = [("slave", q_slave, self._last_slave)]
        if self.drive_master:
            arms.append(("master", q_master, self._last_master))
        for role, measured, commanded in arms:
            if measured is None or commanded is None:
                continue
            err = np.abs(np.asarray(measured) - commanded)
            j = int(np.argmax(err))
            if err[j] > bound_rad:
                return f"{role} tracking error {err[j]:.3f} rad on j{j + 1} above {bound_rad:.3f} rad"
        return None

    def master_limit_violation(self, lower: np.ndarray, upper: np.ndarray) -> str | None:
        """Why the master's image of the trajectory leaves the master's joint range, or None."""
        if not self.drive_master:
            return None
        q_min, q_max = self.trajectory.position_extrema()
        a, b = self.calibration.to_master(q_min), self.calibration.to_master(q_max)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        for j in range(len(lo)):
            if lo[j] < lower[j] or hi[j] > upper[j]:
                return (
                    f"the master's image of the trajectory takes q{j + 1} over [{lo[j]:.4f}, {hi[j]:.4f}] rad, "
                    f"outside the master's limits [{lower[j]:.4f}, {upper[j]:.4f}] rad"
                )
        return None
