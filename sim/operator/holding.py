"""Where the operator holds up an object that another item goes into (T3: the tube the block is put in).

Lifting the tube straight up where it lay leaves its opening wherever the layout put it, often beyond the other
slave's thin top-down workspace. A person lifts it and offers the opening to the other hand: the hold point here
is the lift nearest the object's place (towards the table's centre line and the arms' bases) whose opening the
other pair reaches, at the release point and above it. The tube turns with the wrist (tool yaw), so each
candidate is checked with the pose that the holder's top-down IK gives there and the object's pose in the
gripper predicted from the grasp. Of those, the first whose middle the other pair also reaches from above,
`offer_m` over its top, wins: that is where the camera sees the held object and where a helper brings the other
gripper (an assist's top-down approach); failing that, the first whose opening alone it reaches.
"""

from __future__ import annotations

import math

import numpy as np

from services.arm_controller.top_down_ik import tool_yaw
from sim.tasks.objects import TaskObject
from sim.world import Pair, World, apply_pose, invert_pose

STEP_M = 0.02  # spacing of the candidate hold points along the way to the table's centre line
MAX_SHIFT_M = 0.30
MAX_BACK_M = 0.08  # and towards the arms' bases, where the top-down workspace reaches higher
AIM_SLACK_M = 0.01  # the hand holds the tube within millimetres of the point: the middle is checked this higher


def hold_point(
    world: World,
    obj: TaskObject,
    holder: Pair,
    other: Pair,
    pick_p: np.ndarray,
    lift_m: float,
    entry_dz: float,
    approach_m: float,
    offer_m: float = 0.0,
) -> np.ndarray:
    """The TCP point (`holder`'s base frame) to hold `obj` up at: `lift_m` above `pick_p` (the grasp point, base
    frame), moved the least towards the table's centre line and the bases until `other` reaches the object's
    at-point slot `entry_dz` above its entry height and `approach_m` above that, and (when `offer_m` > 0) the
    object's middle `offer_m` above its top; straight up when no candidate does."""
    kin = world.kinematics
    seed = np.asarray(world.config.home_q, dtype=float)
    straight = np.asarray(pick_p, dtype=float) + np.array([0.0, 0.0, lift_m])
    q_pick = kin.ik_top_down(pick_p, seed)
    if q_pick is None:
        return straight
    T_base = world.T_world_base(holder)
    T_pick = T_base @ kin.fk(q_pick)
    offset = apply_pose(invert_pose(T_pick), obj.base)  # the object in the gripper once grasped at pick_p
    yaw_offset = obj.yaw - tool_yaw(T_pick[:3, :3])
    along = obj.size[2] / 2.0  # the lying tube's opening: half its length along its axis
    centre_y = 0.5 * sum(float(world.T_world_base(p)[1, 3]) for p in (holder, other))
    towards = np.array([0.0, math.copysign(1.0, centre_y - float((T_base @ [*straight, 1.0])[1])), 0.0])
    back = np.array([-1.0, 0.0, 0.0])  # the bases stand at the table's near edge, the work area at +x
    R_base = T_base[:3, :3]
    up = np.array([0.0, 0.0, approach_m])
    shifts = [
        (k * STEP_M, j * STEP_M)
        for k in range(int(MAX_SHIFT_M / STEP_M) + 1)
        for j in range(int(MAX_BACK_M / STEP_M) + 1)
    ]
    shifts.sort(key=lambda s: math.hypot(*s))  # the nearest lift first
    fallback: np.ndarray | None = None
    for along_centre, towards_bases in shifts:
        candidate = straight + R_base.T @ (towards * along_centre + back * towards_bases)
        q = kin.ik_top_down(candidate, seed)
        if q is None or kin.ik_top_down(candidate + up, q) is None:
            continue
        T = T_base @ kin.fk(q)
        base = apply_pose(T, offset)
        yaw = tool_yaw(T[:3, :3]) + yaw_offset
        opening = np.array([base[0] + along * math.cos(yaw), base[1] + along * math.sin(yaw), 0.0])
        opening[2] = base[2] + obj.height / 2.0 + entry_dz
        release = world.to_base(other, opening)
        if (q_other := kin.ik_top_down(release, seed)) is None or kin.ik_top_down(release + up, q_other) is None:
            continue
        middle = world.to_base(other, base + np.array([0.0, 0.0, obj.height + offer_m + AIM_SLACK_M]))
        if offer_m <= 0 or kin.ik_top_down(middle, q_other) is not None:
            return candidate
        fallback = candidate if fallback is None else fallback
    return straight if fallback is None else fallback
