"""Time-optimal jerk-limited joint trajectories from Ruckig, and their sampled form."""

from dataclasses import dataclass

import numpy as np
from ruckig import (
    ControlInterface,
    InputParameter,
    Result,
    Ruckig,
    RuckigError,
    Synchronization,
    Trajectory,
)

from services.arm_controller.limits import PlanningLimits


@dataclass(frozen=True)
class TrajectorySamples:
    """A trajectory sampled at times `t` (s, from its start): rows of q, dq, ddq (rad, rad/s, rad/s²)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


class PlannedTrajectory:
    """A checked joint trajectory starting at t = 0 s and ending at rest at t = `duration`."""

    def __init__(self, trajectory: Trajectory, tcp_target: np.ndarray | None = None) -> None:
        self._trajectory = trajectory
        self.duration: float = float(trajectory.duration)
        self.tcp_target = tcp_target
        self.q_start = self.at(0.0)[0]
        self.q_goal = self.at(self.duration)[0]

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq) at time `t` (s); held at the ends outside [0, duration]."""
        q, dq, ddq = self._trajectory.at_time(min(max(t, 0.0), self.duration))
        return np.array(q), np.array(dq), np.array(ddq)

    def sample(self, dt: float) -> TrajectorySamples:
        """States every `dt` seconds from 0, with the final state at `duration` appended."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"sample period must be finite and > 0 s, got {dt}")
        t = np.append(np.arange(0.0, self.duration, dt), self.duration)
        states = [self._trajectory.at_time(float(ti)) for ti in t]
        q, dq, ddq = (np.array([s[k] for s in states]) for k in range(3))
        return TrajectorySamples(t=t, q=q, dq=dq, ddq=ddq)

    def position_extrema(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint minimum and maximum position over the whole trajectory (rad)."""
        bounds = self._trajectory.position_extrema
        return np.array([b.min for b in bounds]), np.array([b.max for b in bounds])


class JointTrajectoryGenerator:
    """Offline Ruckig calculations under one set of kinematic limits (reuses one Ruckig instance)."""

    def __init__(self, limits: PlanningLimits) -> None:
        self._n = limits.n_joints
        self._otg = Ruckig(self._n)
        self._limits = limits

    def to_position(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, q_goal: np.ndarray) -> Trajectory | str:
        """Time-optimal motion to rest at `q_goal` (phase-synchronized: a straight joint-space line from rest).

        Returns the trajectory, or why Ruckig could not calculate one.
        """
        inp = self._input(q, dq, ddq)
        inp.target_position = list(q_goal)
        inp.synchronization = Synchronization.Phase
        return self._calculate(inp)

    def to_rest(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> Trajectory | str:
        """Time-optimal braking to zero velocity, each joint as fast as its limits allow."""
        inp = self._input(q, dq, ddq)
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = [0.0] * self._n
        inp.synchronization = Synchronization.No
        return self._calculate(inp)

    def _input(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> InputParameter:
        inp = InputParameter(self._n)
        inp.current_position = list(q)
        inp.current_velocity = list(dq)
        inp.current_acceleration = list(ddq)
        inp.max_velocity = list(self._limits.v_max)
        inp.max_acceleration = list(self._limits.a_max)
        inp.max_jerk = list(self._limits.j_max)
        return inp

    def _calculate(self, inp: InputParameter) -> Trajectory | str:
        """The trajectory, or why Ruckig could not calculate one (`Result.Working` is its success code)."""
        trajectory = Trajectory(self._n)
        try:
            result = self._otg.calculate(inp, trajectory)
        except RuckigError as error:
            return str(error).strip()
        return trajectory if result == Result.Working else f"Ruckig returned {result.name}"
