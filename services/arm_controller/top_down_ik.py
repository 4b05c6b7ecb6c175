"""Damped-least-squares IK towards a top-down TCP pose (REFERENCE.md §Kinematics and trajectories).

The error is e = log6(ᵀᶜᵖM_goal) in the TCP frame, its Jacobian Jlog6 · J_LOCAL, and the step
Δq = −Jᵀ (J Jᵀ + λ I)⁻¹ e, integrated and clipped to the joint limits. When the yaw is free, the goal
rotation is the top-down rotation nearest the current one and the error row for spin about the tool
axis (LOCAL angular z) is dropped, which leaves that direction to the null space.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class DlsSettings:
    """Iteration budget and tolerances of the damped-least-squares solve.

    `damping` is λ in (J Jᵀ + λ I); `max_step` caps the largest joint change per iteration (rad); the solve
    gives up after `stall_iterations` iterations without a 1 % drop in ‖e‖.
    """

    max_iterations: int = 40
    damping: float = 1e-6
    max_step: float = 0.5
    position_tolerance: float = 1e-7
    angle_tolerance: float = 1e-7
    stall_iterations: int = 6


def top_down_rotation(yaw: float) -> np.ndarray:
    """Tool z straight down and tool x at angle `yaw` about the base z axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def tool_yaw(rotation: np.ndarray) -> float:
    """Angle of the tool x axis about the base z axis (meaningful when the tool points down)."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def nearest_top_down(rotation: np.ndarray) -> np.ndarray:
    """The top-down rotation reached from `rotation` by the smallest turn of its z axis onto −z."""
    z = rotation[:, 2]
    axis = np.array([-z[1], z[0], 0.0])  # z × (0, 0, −1)
    sin_angle = float(np.linalg.norm(axis))
    angle = float(np.arctan2(sin_angle, float(z @ DOWN)))
    # Straight down (angle 0) or straight up, where the tool x axis is horizontal and as short a turn as any.
    axis = rotation[:, 0] if sin_angle < 1e-9 else axis / sin_angle
    return pin.exp3(axis * angle) @ rotation


def solve_top_down(
    model: pin.Model,
    data: pin.Data,
    tcp_frame: int,
    p_goal: np.ndarray,
    q0: np.ndarray,
    limits: tuple[np.ndarray, np.ndarray],
    yaw: float | None,
    settings: DlsSettings,
) -> np.ndarray | None:
    """Joint angles with the TCP at `p_goal` pointing down (at `yaw` if given), or None if DLS does not converge."""
    lower, upper = limits
    rows = 6 if yaw is not None else 5
    damping = settings.damping * np.eye(rows)
    q = np.clip(q0, lower, upper)
    best, stalled = np.inf, 0
    for _ in range(settings.max_iterations):
        pin.framesForwardKinematics(model, data, q)
        o_M_tcp = data.oMf[tcp_frame]
        goal_rotation = top_down_rotation(yaw) if yaw is not None else nearest_top_down(o_M_tcp.rotation)
        tcp_M_goal = o_M_tcp.actInv(pin.SE3(goal_rotation, p_goal))
        e = pin.log6(tcp_M_goal).vector[:rows]
        e_norm = float(np.linalg.norm(e))
        if np.linalg.norm(e[:3]) < settings.position_tolerance and np.linalg.norm(e[3:]) < settings.angle_tolerance:
            return q
        stalled = stalled + 1 if e_norm > 0.99 * best else 0
        if stalled >= settings.stall_iterations:
            return None
        best = min(best, e_norm)
        J = pin.computeFrameJacobian(model, data, q, tcp_frame, pin.LOCAL)
        J = -(pin.Jlog6(tcp_M_goal.inverse()) @ J)[:rows]
        dq = -J.T @ np.linalg.solve(J @ J.T + damping, e)
        largest = float(np.max(np.abs(dq)))
        if largest > settings.max_step:
            dq *= settings.max_step / largest
        q = np.clip(pin.integrate(model, q, dq), lower, upper)
    return None
