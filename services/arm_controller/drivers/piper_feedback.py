"""The latest PiPER feedback, folded frame by frame into one `ArmState`."""

import math
import struct
import threading

import numpy as np

from . import piper_codec as codec
from .state import ArmFault, ArmMode, ArmRole, ArmState

_JOINTS = 6

_STATUS_FAULTS = {
    codec.ArmStatus.EMERGENCY_STOP: ArmFault.EMERGENCY_STOP,
    codec.ArmStatus.NO_SOLUTION: ArmFault.NO_SOLUTION,
    codec.ArmStatus.SINGULARITY: ArmFault.SINGULARITY,
    codec.ArmStatus.TARGET_EXCEEDS_LIMIT: ArmFault.TARGET_OUT_OF_LIMITS,
    codec.ArmStatus.JOINT_COMMUNICATION_ERR: ArmFault.JOINT_COMMUNICATION,
    codec.ArmStatus.JOINT_BRAKE_NOT_RELEASED: ArmFault.BRAKE_NOT_RELEASED,
    codec.ArmStatus.COLLISION: ArmFault.COLLISION,
    codec.ArmStatus.TEACH_DRAG_OVERSPEED: ArmFault.TEACH_OVERSPEED,
    codec.ArmStatus.JOINT_STATUS_ERR: ArmFault.JOINT_STATUS,
    codec.ArmStatus.OTHER_ERR: ArmFault.OTHER,
    codec.ArmStatus.CONTROLLER_OVER_TEMPERATURE: ArmFault.OVER_TEMPERATURE,
    codec.ArmStatus.RESISTOR_OVER_TEMPERATURE: ArmFault.OVER_TEMPERATURE,
}
_NOT_FAULTS = {
    codec.ArmStatus.NORMAL,
    codec.ArmStatus.TEACHING_RECORD,
    codec.ArmStatus.TEACHING_EXECUTION,
    codec.ArmStatus.TEACHING_PAUSE,
}
# 0x261–0x266 byte 5 bits (arm_feedback_low_spd.py): 0 low voltage, 1 motor hot, 2 over-current,
# 3 driver hot, 4 collision protection, 5 driver error, 7 stall protection; bit 6 is "enabled".
_FOC_FAULTS = (
    (0b1000_0000 | 0b0010_0000 | 0b0000_0100 | 0b0000_0001, ArmFault.JOINT_STATUS),
    (0b0000_1010, ArmFault.OVER_TEMPERATURE),
    (0b0001_0000, ArmFault.COLLISION),
)
_GRIPPER_FAULT_BITS = 0b0011_1111  # 0x2A8 byte 6 bits 0–5 (arm_feedback_gripper.py)
_TEACH_CTRL_MODES = {codec.CtrlMode.TEACHING, codec.CtrlMode.LINKAGE_TEACHING_INPUT}


class PiperFeedback:
    """Written by the CAN reader thread, read by the control thread; every access holds one lock."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._q = np.zeros(_JOINTS)
        self._joint_seen = [False] * _JOINTS
        self._qd = np.full(_JOINTS, math.nan)
        self._foc: list[int | None] = [None] * _JOINTS
        self._status: codec.StatusFeedback | None = None
        self._gripper: codec.GripperFeedback | None = None
        self._joint_stamp_ns: int | None = None
        self.dropped_frames = 0

    def wait_for_joints(self, timeout_s: float) -> bool:
        """Block until all three joint feedback frames have arrived (True) or `timeout_s` passes (False)."""
        with self._changed:
            return self._changed.wait_for(lambda: all(self._joint_seen), timeout_s)

    def apply(self, arbitration_id: int, data: bytes, stamp_ns: int) -> None:
        """Fold one received frame in; frames of unknown ID are ignored, malformed ones counted and dropped."""
        with self._changed:
            try:
                self._apply_locked(arbitration_id, bytes(data), stamp_ns)
            except struct.error:
                self.dropped_frames += 1
                return
            self._changed.notify_all()

    def wait_for_mode(self, role: ArmRole, mode: ArmMode, timeout_s: float) -> bool:
        """Block until the arm reports `mode` (True) or `timeout_s` passes (False)."""
        with self._changed:
            return self._changed.wait_for(lambda: self._mode(role)[0] is mode, timeout_s)

    def wait_for_enabled(self, timeout_s: float) -> bool:
        """Block until all six joint drivers report enabled (True) or `timeout_s` passes (False)."""
        with self._changed:
            return self._changed.wait_for(self._enabled, timeout_s)

    def _apply_locked(self, arbitration_id: int, data: bytes, stamp_ns: int) -> None:
        if arbitration_id in codec.JOINT_FEEDBACK_IDS:
            pair = codec.JOINT_FEEDBACK_IDS.index(arbitration_id)
            self._q[2 * pair : 2 * pair + 2] = codec.decode_joint_pair(data)
            self._joint_seen[2 * pair] = self._joint_seen[2 * pair + 1] = True
            self._joint_stamp_ns = stamp_ns
        elif arbitration_id == codec.PiperCanId.STATUS_FEEDBACK:
            self._status = codec.decode_status(data)
        elif arbitration_id == codec.PiperCanId.GRIPPER_FEEDBACK:
            self._gripper = codec.decode_gripper_feedback(data)
        elif arbitration_id in codec.HIGH_SPEED_FEEDBACK_IDS:
            self._qd[codec.HIGH_SPEED_FEEDBACK_IDS.index(arbitration_id)] = codec.decode_high_speed(data).speed_rad_s
        elif arbitration_id in codec.LOW_SPEED_FEEDBACK_IDS:
            self._foc[codec.LOW_SPEED_FEEDBACK_IDS.index(arbitration_id)] = codec.decode_low_speed(data).foc_status

    def reported_mode(self, role: ArmRole) -> ArmMode:
        """The mode the latest status frame (0x2A1) reports; idle before the first."""
        with self._lock:
            return self._mode(role)[0]

    def state(self, role: ArmRole, now_ns: int, stale_after_ns: int, bus_error: bool) -> ArmState:
        """The state as of now. Velocities and gripper opening are NaN until the arm has reported them."""
        with self._lock:
            faults = self._faults()
            if self._joint_stamp_ns is None or now_ns - self._joint_stamp_ns > stale_after_ns:
                faults.add(ArmFault.FEEDBACK_STALE)
            if bus_error:
                faults.add(ArmFault.BUS_ERROR)
            mode, external = self._mode(role)
            if external:
                faults.add(ArmFault.EXTERNAL_CONTROL)
            return ArmState(
                stamp_ns=self._joint_stamp_ns or 0,
                joint_positions=self._q.copy(),
                joint_velocities=self._qd.copy(),
                gripper_opening_m=self._gripper.opening_m if self._gripper else math.nan,
                mode=mode,
                enabled=self._enabled(),
                faults=frozenset(faults),
            )

    def _enabled(self) -> bool:
        return all(foc is not None and foc & codec.FOC_DRIVER_ENABLED for foc in self._foc)

    def _mode(self, role: ArmRole) -> tuple[ArmMode, bool]:
        ctrl = self._status.ctrl_mode if self._status else codec.CtrlMode.STANDBY
        if ctrl == codec.CtrlMode.STANDBY:
            return ArmMode.IDLE, False
        if ctrl == codec.CtrlMode.CAN:
            return (ArmMode.POSITION if role is ArmRole.SLAVE else ArmMode.MOTION_OUTPUT), False
        if ctrl in _TEACH_CTRL_MODES:
            return ArmMode.TEACH, False
        return ArmMode.IDLE, True

    def _faults(self) -> set[ArmFault]:
        faults: set[ArmFault] = set()
        if self._status is not None:
            status = self._status.arm_status
            if status not in _NOT_FAULTS:
                faults.add(_STATUS_FAULTS.get(status, ArmFault.OTHER))
            if self._status.err_code & codec.ERR_ANGLE_LIMIT_MASK:
                faults.add(ArmFault.JOINT_ANGLE_LIMIT)
            if self._status.err_code & codec.ERR_COMMUNICATION_MASK:
                faults.add(ArmFault.JOINT_COMMUNICATION)
        for foc in self._foc:
            faults.update(fault for bits, fault in _FOC_FAULTS if foc is not None and foc & bits)
        if self._gripper is not None and self._gripper.status & _GRIPPER_FAULT_BITS:
            faults.add(ArmFault.GRIPPER_FAULT)
        return faults
