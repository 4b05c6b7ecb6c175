"""Assistive approach planning: TCP target, top-down IK, a Ruckig trajectory, and the checks on it.

A plan either comes back as a `PlannedTrajectory` that has passed every check (joint limits over the whole
trajectory, TCP inside the workspace box, TCP and joints 3–6 above the table, nothing in the arm's base) or
as a `PlanRefusal` naming what failed; nothing is half-planned.
"""

from enum import StrEnum

import msgspec
import numpy as np

from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.limits import PlanningLimits
from services.arm_controller.trajectory import JointTrajectoryGenerator, PlannedTrajectory

# Slack on joint-limit comparisons for Ruckig's floating-point extrema (rad).
LIMIT_SLACK_RAD = 1e-9
APPROACH_STEP_M = 0.01  # an unreachable approach height is lowered in these steps


class RefusalReason(StrEnum):
    """Why a plan was refused."""

    INVALID_TARGET = "invalid_target"
    JOINT_LIMITS = "joint_limits"
    WORKSPACE = "workspace"
    NO_IK = "no_ik"
    TRAJECTORY = "trajectory"


class PlanRefusal(msgspec.Struct, frozen=True):
    """A refused plan: a reason code and a message that says what to change."""

    reason: RefusalReason
    message: str


def tcp_target_position(p_object: np.ndarray, d_approach: np.ndarray) -> np.ndarray:
    """TCP target from the object position and the task's approach offset, both in the pair's base frame."""
    return np.asarray(p_object, dtype=float) + np.asarray(d_approach, dtype=float)  # eq. tcp_target_position


def _finite_vector(name: str, value: object, n: int) -> np.ndarray | PlanRefusal:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return PlanRefusal(RefusalReason.INVALID_TARGET, f"{name} is not numeric: {value!r}")
    if v.shape != (n,):
        return PlanRefusal(RefusalReason.INVALID_TARGET, f"{name} has shape {v.shape}, need ({n},)")
    if not np.all(np.isfinite(v)):
        return PlanRefusal(RefusalReason.INVALID_TARGET, f"{name} has non-finite values: {v}")
    return v


class ApproachPlanner:
    """Plans top-down approaches and braking stops for one arm under one set of `PlanningLimits`."""

    def __init__(self, kinematics: ArmKinematics, limits: PlanningLimits) -> None:
        if limits.n_joints != kinematics.n_joints:
            raise ValueError(f"planning limits describe {limits.n_joints} joints, the arm has {kinematics.n_joints}")
        self.kinematics = kinematics
        self.limits = limits
        self._generator = JointTrajectoryGenerator(limits)

    def plan(
        self,
        q: np.ndarray,
        p_object: np.ndarray,
        d_approach: np.ndarray,
        dq: np.ndarray | None = None,
        ddq: np.ndarray | None = None,
        yaw: float | None = None,
    ) -> PlannedTrajectory | PlanRefusal:
        """Trajectory from state (q, dq, ddq) to rest with the TCP at p_object + d_approach, tool pointing down.

        `yaw` sets the gripper's yaw about the vertical (rad), taken modulo π since the parallel gripper is
        symmetric; None leaves it free (see `ArmKinematics.ik_top_down`).
        """
        inputs = self._validated(q, dq, ddq, p_object, d_approach, yaw)
        if isinstance(inputs, PlanRefusal):
            return inputs
        q0, dq0, ddq0, p_o, d_a = inputs
        p_tcp = tcp_target_position(p_o, d_a)
        refusal = self._check_start(q0) or self._check_target(p_tcp)
        if refusal is not None:
            return refusal
        q_goal = self._top_down_goal(p_tcp, q0, yaw)
        lowest = p_o[2] + self.limits.min_approach_clearance
        lowerable = self.limits.min_approach_clearance > 0 and p_tcp[2] > lowest
        if q_goal is None and lowerable:
            for z in np.arange(p_tcp[2] - APPROACH_STEP_M, lowest - 1e-9, -APPROACH_STEP_M):
                lowered = np.array([p_tcp[0], p_tcp[1], z])
                if (
                    self._check_target(lowered) is None
                    and (q_goal := self._top_down_goal(lowered, q0, yaw)) is not None
                ):
                    p_tcp = lowered  # the highest approach the arm reaches, at least min_approach_clearance up
                    break
        if q_goal is None:
            yaw_text = "free yaw" if yaw is None else f"yaw {yaw:.3f} rad or that + π"
            lowered = f", nor down to z = {lowest:.3f} m" if lowerable else ""
            return PlanRefusal(
                RefusalReason.NO_IK,
                f"no top-down IK solution within the joint limits for TCP target {_xyz(p_tcp)} m ({yaw_text}){lowered}",
            )
        trajectory = self._generator.to_position(q0, dq0, ddq0, q_goal)
        if isinstance(trajectory, str):
            return PlanRefusal(RefusalReason.TRAJECTORY, f"no trajectory to the IK solution: {trajectory}")
        planned = PlannedTrajectory(trajectory, tcp_target=p_tcp)
        return self._check_extrema(planned) or self._check_path(planned) or planned

    def stop(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray | None = None) -> PlannedTrajectory:
        """Jerk-limited braking from (q, dq, ddq) to zero velocity, each joint as fast as its limits allow.

        A stop is never refused: it is what happens when anything else fails. Its reach beyond the joint
        limits, if any, shows in `position_extrema()`.
        """
        n = self.kinematics.n_joints
        state = [
            _finite_vector(name, value, n)
            for name, value in (("q", q), ("dq", dq), ("ddq", np.zeros(n) if ddq is None else ddq))
        ]
        for checked in state:
            if isinstance(checked, PlanRefusal):
                raise ValueError(f"cannot plan a stop: {checked.message}")
        trajectory = self._generator.to_rest(*state)
        if isinstance(trajectory, str):
            raise RuntimeError(f"Ruckig could not plan a stop from q={state[0]}, dq={state[1]}: {trajectory}")
        return PlannedTrajectory(trajectory)

    def _validated(
        self,
        q: object,
        dq: object | None,
        ddq: object | None,
        p_object: object,
        d_approach: object,
        yaw: float | None,
    ) -> list[np.ndarray] | PlanRefusal:
        n = self.kinematics.n_joints
        inputs = [
            _finite_vector("current q", q, n),
            _finite_vector("current dq", np.zeros(n) if dq is None else dq, n),
            _finite_vector("current ddq", np.zeros(n) if ddq is None else ddq, n),
            _finite_vector("object position", p_object, 3),
            _finite_vector("approach offset", d_approach, 3),
        ]
        for checked in inputs:
            if isinstance(checked, PlanRefusal):
                return checked
        if yaw is not None and not np.isfinite(yaw):
            return PlanRefusal(RefusalReason.INVALID_TARGET, f"yaw is {yaw}; it must be finite or None")
        return inputs

    def _top_down_goal(self, p_tcp: np.ndarray, q: np.ndarray, yaw: float | None) -> np.ndarray | None:
        if yaw is None:
            return self.kinematics.ik_top_down(p_tcp, q)
        # A parallel gripper turned by π grasps the same way: take whichever yaw needs less wrist roll.
        solutions = [self.kinematics.ik_top_down(p_tcp, q, y) for y in (yaw, yaw + np.pi)]
        found = [s for s in solutions if s is not None]
        return min(found, key=lambda s: abs(s[-1] - q[-1])) if found else None

    def _check_start(self, q: np.ndarray) -> PlanRefusal | None:
        lower, upper = self.kinematics.lower, self.kinematics.upper
        for j in range(len(q)):
            if not lower[j] - LIMIT_SLACK_RAD <= q[j] <= upper[j] + LIMIT_SLACK_RAD:
                return PlanRefusal(
                    RefusalReason.JOINT_LIMITS,
                    f"current q{j + 1} = {q[j]:.4f} rad is outside [{lower[j]:.4f}, {upper[j]:.4f}] rad",
                )
        return None

    def _check_target(self, p_tcp: np.ndarray) -> PlanRefusal | None:
        box_violation = self.limits.workspace.violation(p_tcp)
        if box_violation is not None:
            return PlanRefusal(RefusalReason.WORKSPACE, f"TCP target {_xyz(p_tcp)} m: {box_violation}")
        floor = self.limits.table_z + self.limits.table_clearance
        if p_tcp[2] < floor:
            return PlanRefusal(
                RefusalReason.WORKSPACE,
                f"TCP target {_xyz(p_tcp)} m is below the table clearance plane z = {floor:.3f} m",
            )
        return None

    def _check_extrema(self, planned: PlannedTrajectory) -> PlanRefusal | None:
        # The free Ruckig ignores min/max_position, so an overshoot from a moving start is caught here.
        q_min, q_max = planned.position_extrema()
        lower, upper = self.kinematics.lower, self.kinematics.upper
        for j in range(len(q_min)):
            if q_min[j] < lower[j] - LIMIT_SLACK_RAD or q_max[j] > upper[j] + LIMIT_SLACK_RAD:
                return PlanRefusal(
                    RefusalReason.JOINT_LIMITS,
                    f"trajectory takes q{j + 1} over [{q_min[j]:.4f}, {q_max[j]:.4f}] rad, "
                    f"outside its limits [{lower[j]:.4f}, {upper[j]:.4f}] rad",
                )
        return None

    def _check_path(self, planned: PlannedTrajectory) -> PlanRefusal | None:
        """Sample the trajectory; the TCP must stay in the box, joints 3–6 and TCP above table and clear of base."""
        samples = planned.sample(self.limits.path_check_dt)
        points = self.kinematics.distal_points_along(samples.q)
        floor = self.limits.table_z + self.limits.table_clearance
        in_box = self.limits.workspace.contains(points[:, -1])
        above_table = np.all(points[:, :, 2] >= floor, axis=1)
        keep_out = self.kinematics.keep_out
        clear_of_base = np.all(keep_out.clear(points), axis=1) if keep_out is not None else np.ones_like(in_box)
        failing = np.flatnonzero(~(in_box & above_table & clear_of_base))
        if failing.size == 0:
            return None
        i = int(failing[0])
        at = f"at t = {samples.t[i]:.3f} s of {planned.duration:.3f} s"
        if not in_box[i]:
            violation = self.limits.workspace.violation(points[i, -1])
            return PlanRefusal(RefusalReason.WORKSPACE, f"TCP path {at}: {violation}")
        if not above_table[i]:
            low = int(np.argmin(points[i, :, 2]))
            return PlanRefusal(
                RefusalReason.WORKSPACE,
                f"{self.kinematics.distal_point_names[low]} {at} is at z = {points[i, low, 2]:.4f} m, "
                f"below the table clearance plane z = {floor:.3f} m",
            )
        return PlanRefusal(
            RefusalReason.WORKSPACE, f"path {at}: {keep_out.violation(points[i], self.kinematics.distal_point_names)}"
        )


def _xyz(p: np.ndarray) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f})"
