"""Value types shared by every arm driver: roles, modes, faults, state and capabilities."""

from dataclasses import dataclass
from enum import StrEnum

import numpy as np


class ArmRole(StrEnum):
    """Which side of a leader–follower pair an arm is."""

    MASTER = "master"
    SLAVE = "slave"


class ArmMode(StrEnum):
    """What an arm does with commands.

    `position` streams joint targets to a slave. `teach` makes a master a backdrivable teaching input (the
    operator moves it; it ignores position commands). `motion_output` makes a master follow commands, as an
    assist episode needs.
    """

    IDLE = "idle"
    POSITION = "position"
    TEACH = "teach"
    MOTION_OUTPUT = "motion_output"


COMMAND_MODES = frozenset({ArmMode.POSITION, ArmMode.MOTION_OUTPUT})


class ArmFault(StrEnum):
    """Error and warning flags an arm reports."""

    EMERGENCY_STOP = "emergency_stop"
    NO_SOLUTION = "no_solution"
    SINGULARITY = "singularity"
    TARGET_OUT_OF_LIMITS = "target_out_of_limits"
    JOINT_ANGLE_LIMIT = "joint_angle_limit"
    JOINT_COMMUNICATION = "joint_communication"
    JOINT_STATUS = "joint_status"
    BRAKE_NOT_RELEASED = "brake_not_released"
    COLLISION = "collision"
    TEACH_OVERSPEED = "teach_overspeed"
    OVER_TEMPERATURE = "over_temperature"
    GRIPPER_FAULT = "gripper_fault"
    OTHER = "other"
    EXTERNAL_CONTROL = "external_control"
    FEEDBACK_STALE = "feedback_stale"
    BUS_ERROR = "bus_error"


@dataclass(frozen=True, slots=True)
class ArmState:
    """One snapshot of an arm, stamped in integer ns by the driver's clock when its joint feedback arrived."""

    stamp_ns: int
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    gripper_opening_m: float
    mode: ArmMode
    enabled: bool
    faults: frozenset[ArmFault]

    def __post_init__(self) -> None:
        self.joint_positions.setflags(write=False)
        self.joint_velocities.setflags(write=False)


@dataclass(frozen=True, slots=True)
class ArmCapabilities:
    """What a driver's arm can do; the controller plans around these."""

    joint_count: int
    has_gripper: bool
    can_drive_master: bool
    command_rate_hz_max: float
    gripper_opening_max_m: float
    modes: frozenset[ArmMode]


def modes_for_role(role: ArmRole, can_drive_master: bool) -> frozenset[ArmMode]:
    """The modes an arm of this role accepts: a slave streams positions, a master teaches or is driven."""
    if role is ArmRole.SLAVE:
        return frozenset({ArmMode.IDLE, ArmMode.POSITION})
    modes = {ArmMode.IDLE, ArmMode.TEACH}
    if can_drive_master:
        modes.add(ArmMode.MOTION_OUTPUT)
    return frozenset(modes)
