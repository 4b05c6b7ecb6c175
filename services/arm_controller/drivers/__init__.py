"""Arm drivers: the `ArmDriver` interface, its backends by type name, and their typed configs."""

from .base import ArmDriver, ArmDriverConfig, Clock
from .errors import (
    ArmConnectionError,
    ArmDriverError,
    ArmNotConnectedError,
    ArmStateError,
    BackendUnavailableError,
    CommandRejectedError,
    JointLimitError,
    NonFiniteCommandError,
)
from .limits import PIPER_LIMITS, JointLimits
from .piper import PiperArm, PiperArmConfig
from .registry import arm_backend, arm_config_from_mapping, make_arm_driver, register_arm_backend
from .state import ArmCapabilities, ArmFault, ArmMode, ArmRole, ArmState, modes_for_role

__all__ = [
    "PIPER_LIMITS",
    "ArmCapabilities",
    "ArmConnectionError",
    "ArmDriver",
    "ArmDriverConfig",
    "ArmDriverError",
    "ArmFault",
    "ArmMode",
    "ArmNotConnectedError",
    "ArmRole",
    "ArmState",
    "ArmStateError",
    "BackendUnavailableError",
    "Clock",
    "CommandRejectedError",
    "JointLimitError",
    "JointLimits",
    "NonFiniteCommandError",
    "PiperArm",
    "PiperArmConfig",
    "arm_backend",
    "arm_config_from_mapping",
    "make_arm_driver",
    "modes_for_role",
    "register_arm_backend",
]
