"""AgileX PiPER CAN frames (1 Mbit/s, 11-bit IDs, 8 data bytes, big-endian), encoded as piper_sdk 0.6.2 does.

Layouts follow piper_sdk's `protocol/protocol_v2/piper_protocol_v2.py` (`EncodeMessage`/`DecodeMessage`)
and the message classes under `piper_msgs/msg_v2/`; each encoder names its source. Pure: no python-can.
"""

import math
import struct
from collections.abc import Sequence
from enum import IntEnum
from typing import NamedTuple


class PiperCanId(IntEnum):
    """Arbitration IDs (piper_sdk `piper_msgs/msg_v2/can_id.py`)."""

    MOTION_CTRL_1 = 0x150
    MOTION_CTRL_2 = 0x151
    JOINT_CTRL_12 = 0x155
    JOINT_CTRL_34 = 0x156
    JOINT_CTRL_56 = 0x157
    GRIPPER_CTRL = 0x159
    MASTER_SLAVE_CONFIG = 0x470
    MOTOR_ENABLE = 0x471
    STATUS_FEEDBACK = 0x2A1
    JOINT_FEEDBACK_12 = 0x2A5
    JOINT_FEEDBACK_34 = 0x2A6
    JOINT_FEEDBACK_56 = 0x2A7
    GRIPPER_FEEDBACK = 0x2A8


JOINT_CTRL_IDS = (PiperCanId.JOINT_CTRL_12, PiperCanId.JOINT_CTRL_34, PiperCanId.JOINT_CTRL_56)
JOINT_FEEDBACK_IDS = (PiperCanId.JOINT_FEEDBACK_12, PiperCanId.JOINT_FEEDBACK_34, PiperCanId.JOINT_FEEDBACK_56)
# Per-joint driver feedback, node IDs 1…6 (can_id.py ARM_INFO_HIGH/LOW_SPD_FEEDBACK_1…6).
HIGH_SPEED_FEEDBACK_IDS = tuple(range(0x251, 0x257))
LOW_SPEED_FEEDBACK_IDS = tuple(range(0x261, 0x267))


class CtrlMode(IntEnum):
    """0x151 byte 0 and 0x2A1 byte 0 (arm_feedback_status.py `CtrlMode`)."""

    STANDBY = 0x00
    CAN = 0x01
    TEACHING = 0x02
    ETHERNET = 0x03
    WIFI = 0x04
    REMOTE = 0x05
    LINKAGE_TEACHING_INPUT = 0x06
    OFFLINE_TRAJECTORY = 0x07


class MoveMode(IntEnum):
    """0x151 byte 1 and 0x2A1 byte 2 (arm_motion_ctrl_2.py)."""

    P = 0x00
    J = 0x01
    L = 0x02
    C = 0x03
    MIT = 0x04
    CPV = 0x05


class ArmStatus(IntEnum):
    """0x2A1 byte 1 (arm_feedback_status.py `ArmStatus`)."""

    NORMAL = 0x00
    EMERGENCY_STOP = 0x01
    NO_SOLUTION = 0x02
    SINGULARITY = 0x03
    TARGET_EXCEEDS_LIMIT = 0x04
    JOINT_COMMUNICATION_ERR = 0x05
    JOINT_BRAKE_NOT_RELEASED = 0x06
    COLLISION = 0x07
    TEACH_DRAG_OVERSPEED = 0x08
    JOINT_STATUS_ERR = 0x09
    OTHER_ERR = 0x0A
    TEACHING_RECORD = 0x0B
    TEACHING_EXECUTION = 0x0C
    TEACHING_PAUSE = 0x0D
    CONTROLLER_OVER_TEMPERATURE = 0x0E
    RESISTOR_OVER_TEMPERATURE = 0x0F


class EStop(IntEnum):
    """0x150 byte 0 (arm_motion_ctrl_1.py); the SDK's ResetPiper sends RESUME too: the arm loses power."""

    NONE = 0x00
    STOP = 0x01
    RESUME = 0x02


class Linkage(IntEnum):
    """0x470 byte 0 (arm_master_slave_config.py)."""

    TEACHING_INPUT = 0xFA
    MOTION_OUTPUT = 0xFC


ALL_MOTORS = 7  # 0x471 byte 0; piper_sdk's EnablePiper/DisablePiper address all motors as 7
MOTOR_DISABLE, MOTOR_ENABLE = 0x01, 0x02  # 0x471 byte 1
MIT_OFF = 0x00  # 0x151 byte 3: position-velocity mode
GRIPPER_DISABLE, GRIPPER_ENABLE = 0x00, 0x01  # 0x159 byte 6
GRIPPER_EFFORT_FULL_SCALE = 5000  # 0x159 bytes 4–5, 0.001 N·m, range 0–5000 (arm_gripper_ctrl.py)
FOC_DRIVER_ENABLED = 1 << 6  # 0x261–0x266 byte 5 and 0x2A8 byte 6, bit 6
ERR_ANGLE_LIMIT_MASK = 0x3F00  # 0x2A1 byte 6 bits 0–5: joints 1–6 past their angle limit
ERR_COMMUNICATION_MASK = 0x003F  # 0x2A1 byte 7 bits 0–5: joints 1–6 not answering


class CanFrame(NamedTuple):
    """A standard-ID CAN data frame."""

    arbitration_id: int
    data: bytes


class MotionCtrl2(NamedTuple):
    ctrl_mode: int
    move_mode: int
    speed_percent: int
    mit_mode: int


class GripperCommand(NamedTuple):
    opening_m: float
    effort_raw: int
    code: int
    set_zero: int


class StatusFeedback(NamedTuple):
    ctrl_mode: int
    arm_status: int
    mode_feed: int
    teach_status: int
    motion_status: int
    trajectory_num: int
    err_code: int


class GripperFeedback(NamedTuple):
    opening_m: float
    effort_raw: int
    status: int


class HighSpeedFeedback(NamedTuple):
    speed_rad_s: float
    current_raw: int
    position_raw: int


class LowSpeedFeedback(NamedTuple):
    voltage_raw: int
    driver_temp_c: int
    motor_temp_c: int
    foc_status: int
    bus_current_raw: int


_JOINT_PAIR = struct.Struct(">ii")  # two int32, 0.001° (JointCtrl_12/34/56, JointFeedBack_12/34/56)
_MOTION_CTRL_1 = struct.Struct(">BBB5x")  # e-stop, track ctrl, drag-teach ctrl (MotionCtrl_1)
_MOTION_CTRL_2 = struct.Struct(">BBBBBB2x")  # ctrl, move, speed %, mit, residence, install (MotionCtrl_2)
_GRIPPER_CTRL = struct.Struct(">iHBB")  # µm int32, effort uint16, code, set-zero (GripperCtrl)
_MASTER_SLAVE = struct.Struct(">BBBB4x")  # linkage, feedback/ctrl/linkage ID offsets (MasterSlaveModeConfig)
_MOTOR_ENABLE = struct.Struct(">BB6x")  # motor number, enable flag (MotorEnableDisableConfig)
_STATUS = struct.Struct(">BBBBBBH")  # ARM_STATUS_FEEDBACK: err_code is bytes 6–7 as one uint16
_GRIPPER_FEEDBACK = struct.Struct(">ihBx")  # µm int32, effort int16, status (ARM_GRIPPER_FEEDBACK)
_HIGH_SPEED = struct.Struct(">hhi")  # speed 0.001 rad/s, current 0.001 A, position (HIGH_SPD_FEEDBACK)
_LOW_SPEED = struct.Struct(">HhbBH")  # 0.1 V, driver °C, motor °C, FOC status, bus current (LOW_SPD)


def rad_to_millidegrees(q_rad: float) -> int:
    """0.001° units, rounded as the SDK demos do (`round(rad * 57295.7795)`)."""
    return round(math.degrees(q_rad) * 1000.0)


def millidegrees_to_rad(raw: int) -> float:
    return math.radians(raw / 1000.0)


def encode_motor_enable(enabled: bool, motor: int = ALL_MOTORS) -> CanFrame:
    return CanFrame(PiperCanId.MOTOR_ENABLE, _MOTOR_ENABLE.pack(motor, MOTOR_ENABLE if enabled else MOTOR_DISABLE))


def decode_motor_enable(data: bytes) -> tuple[int, bool]:
    motor, flag = _MOTOR_ENABLE.unpack(data)
    return motor, flag == MOTOR_ENABLE


def encode_motion_ctrl_1(estop: EStop) -> CanFrame:
    return CanFrame(PiperCanId.MOTION_CTRL_1, _MOTION_CTRL_1.pack(estop, 0, 0))


def decode_motion_ctrl_1(data: bytes) -> int:
    return _MOTION_CTRL_1.unpack(data)[0]


def encode_motion_ctrl_2(ctrl_mode: CtrlMode, move_mode: MoveMode, speed_percent: int) -> CanFrame:
    return CanFrame(PiperCanId.MOTION_CTRL_2, _MOTION_CTRL_2.pack(ctrl_mode, move_mode, speed_percent, MIT_OFF, 0, 0))


def decode_motion_ctrl_2(data: bytes) -> MotionCtrl2:
    return MotionCtrl2(*_MOTION_CTRL_2.unpack(data)[:4])


def _encode_joint_pairs(ids: Sequence[int], q_rad: Sequence[float]) -> tuple[CanFrame, ...]:
    raw = [rad_to_millidegrees(q) for q in q_rad]
    return tuple(CanFrame(ids[i], _JOINT_PAIR.pack(raw[2 * i], raw[2 * i + 1])) for i in range(3))


def encode_joint_ctrl(q_rad: Sequence[float]) -> tuple[CanFrame, ...]:
    """Joint targets j1…j6 as frames 0x155, 0x156, 0x157."""
    return _encode_joint_pairs(JOINT_CTRL_IDS, q_rad)


def encode_joint_feedback(q_rad: Sequence[float]) -> tuple[CanFrame, ...]:
    """Joint angles j1…j6 as frames 0x2A5, 0x2A6, 0x2A7."""
    return _encode_joint_pairs(JOINT_FEEDBACK_IDS, q_rad)


def decode_joint_pair(data: bytes) -> tuple[float, float]:
    """One joint command or feedback frame as two angles in rad."""
    a, b = _JOINT_PAIR.unpack(data)
    return millidegrees_to_rad(a), millidegrees_to_rad(b)


def encode_gripper_ctrl(opening_m: float, effort_raw: int, code: int = GRIPPER_ENABLE) -> CanFrame:
    return CanFrame(PiperCanId.GRIPPER_CTRL, _GRIPPER_CTRL.pack(round(opening_m * 1e6), effort_raw, code, 0))


def decode_gripper_ctrl(data: bytes) -> GripperCommand:
    opening_um, effort, code, set_zero = _GRIPPER_CTRL.unpack(data)
    return GripperCommand(opening_um / 1e6, effort, code, set_zero)


def encode_master_slave(linkage: Linkage) -> CanFrame:
    """No ID offsets: feedback stays on 0x2Ax and commands on 0x15x."""
    return CanFrame(PiperCanId.MASTER_SLAVE_CONFIG, _MASTER_SLAVE.pack(linkage, 0, 0, 0))


def decode_master_slave(data: bytes) -> int:
    return _MASTER_SLAVE.unpack(data)[0]


def encode_status(status: StatusFeedback) -> CanFrame:
    return CanFrame(PiperCanId.STATUS_FEEDBACK, _STATUS.pack(*status))


def decode_status(data: bytes) -> StatusFeedback:
    return StatusFeedback(*_STATUS.unpack(data))


def encode_gripper_feedback(opening_m: float, effort_raw: int, status: int) -> CanFrame:
    return CanFrame(PiperCanId.GRIPPER_FEEDBACK, _GRIPPER_FEEDBACK.pack(round(opening_m * 1e6), effort_raw, status))


def decode_gripper_feedback(data: bytes) -> GripperFeedback:
    opening_um, effort, status = _GRIPPER_FEEDBACK.unpack(data)
    return GripperFeedback(opening_um / 1e6, effort, status)


def encode_high_speed(joint: int, speed_rad_s: float, current_raw: int = 0, position_raw: int = 0) -> CanFrame:
    """Driver feedback of joint 1…6; speed in 0.001 rad/s."""
    data = _HIGH_SPEED.pack(round(speed_rad_s * 1000.0), current_raw, position_raw)
    return CanFrame(HIGH_SPEED_FEEDBACK_IDS[joint - 1], data)


def decode_high_speed(data: bytes) -> HighSpeedFeedback:
    speed, current, position = _HIGH_SPEED.unpack(data)
    return HighSpeedFeedback(speed / 1000.0, current, position)


def encode_low_speed(joint: int, foc_status: int, voltage_raw: int = 240, temp_c: int = 30) -> CanFrame:
    """Driver status of joint 1…6; bit 6 of `foc_status` means enabled."""
    return CanFrame(LOW_SPEED_FEEDBACK_IDS[joint - 1], _LOW_SPEED.pack(voltage_raw, temp_c, temp_c, foc_status, 0))


def decode_low_speed(data: bytes) -> LowSpeedFeedback:
    return LowSpeedFeedback(*_LOW_SPEED.unpack(data))
