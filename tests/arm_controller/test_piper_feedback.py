"""PiPER feedback frames fold into the ArmState the controller sees: modes, faults, enable, staleness."""

import math

import numpy as np
import pytest

from services.arm_controller.drivers import ArmFault, ArmMode, ArmRole
from services.arm_controller.drivers import piper_codec as codec
from services.arm_controller.drivers.piper_feedback import PiperFeedback

STALE_NS = 100_000_000


def status(ctrl_mode=codec.CtrlMode.CAN, arm_status=codec.ArmStatus.NORMAL, err_code=0) -> codec.CanFrame:
    return codec.encode_status(codec.StatusFeedback(ctrl_mode, arm_status, codec.MoveMode.J, 0, 0, 0, err_code))


def fed(*frames: codec.CanFrame, stamp_ns: int = 1_000) -> PiperFeedback:
    feedback = PiperFeedback()
    for frame in frames:
        feedback.apply(frame.arbitration_id, frame.data, stamp_ns)
    return feedback


def state_of(feedback: PiperFeedback, role=ArmRole.SLAVE, now_ns=1_000):
    return feedback.state(role, now_ns=now_ns, stale_after_ns=STALE_NS, bus_error=False)


def test_joint_feedback_becomes_positions_stamped_with_their_arrival_time():
    q = np.array([0.1, 1.2, -0.7, 0.3, -0.2, 1.9])
    state = state_of(fed(*codec.encode_joint_feedback(q), stamp_ns=42_000), now_ns=42_000)
    np.testing.assert_allclose(state.joint_positions, q, atol=1e-5)
    assert state.stamp_ns == 42_000
    assert ArmFault.FEEDBACK_STALE not in state.faults


def test_velocities_and_gripper_are_nan_until_the_arm_reports_them():
    state = state_of(fed(*codec.encode_joint_feedback(np.zeros(6))))
    assert np.all(np.isnan(state.joint_velocities))
    assert math.isnan(state.gripper_opening_m)
    reported = fed(codec.encode_high_speed(2, 0.75), codec.encode_gripper_feedback(0.031, 0, 0))
    state = state_of(reported)
    assert state.joint_velocities[1] == pytest.approx(0.75)
    assert state.gripper_opening_m == pytest.approx(0.031)


def test_feedback_older_than_the_stale_limit_is_flagged():
    feedback = fed(*codec.encode_joint_feedback(np.zeros(6)), stamp_ns=0)
    assert ArmFault.FEEDBACK_STALE not in state_of(feedback, now_ns=STALE_NS).faults
    assert ArmFault.FEEDBACK_STALE in state_of(feedback, now_ns=STALE_NS + 1).faults
    assert ArmFault.FEEDBACK_STALE in state_of(PiperFeedback()).faults


@pytest.mark.parametrize(
    ("ctrl_mode", "role", "mode", "external"),
    [
        (codec.CtrlMode.STANDBY, ArmRole.SLAVE, ArmMode.IDLE, False),
        (codec.CtrlMode.CAN, ArmRole.SLAVE, ArmMode.POSITION, False),
        (codec.CtrlMode.CAN, ArmRole.MASTER, ArmMode.MOTION_OUTPUT, False),
        (codec.CtrlMode.LINKAGE_TEACHING_INPUT, ArmRole.MASTER, ArmMode.TEACH, False),
        (codec.CtrlMode.TEACHING, ArmRole.MASTER, ArmMode.TEACH, False),
        (codec.CtrlMode.ETHERNET, ArmRole.SLAVE, ArmMode.IDLE, True),
        (codec.CtrlMode.REMOTE, ArmRole.SLAVE, ArmMode.IDLE, True),
    ],
)
def test_reported_control_mode_maps_to_arm_mode(ctrl_mode, role, mode, external):
    state = state_of(fed(status(ctrl_mode)), role=role)
    assert state.mode is mode
    assert (ArmFault.EXTERNAL_CONTROL in state.faults) is external


@pytest.mark.parametrize(
    ("arm_status", "fault"),
    [
        (codec.ArmStatus.EMERGENCY_STOP, ArmFault.EMERGENCY_STOP),
        (codec.ArmStatus.TARGET_EXCEEDS_LIMIT, ArmFault.TARGET_OUT_OF_LIMITS),
        (codec.ArmStatus.COLLISION, ArmFault.COLLISION),
        (codec.ArmStatus.JOINT_COMMUNICATION_ERR, ArmFault.JOINT_COMMUNICATION),
        (codec.ArmStatus.RESISTOR_OVER_TEMPERATURE, ArmFault.OVER_TEMPERATURE),
        (0x3C, ArmFault.OTHER),
    ],
)
def test_arm_status_faults_are_reported(arm_status, fault):
    assert state_of(fed(status(arm_status=arm_status))).faults == {fault, ArmFault.FEEDBACK_STALE}


def test_teaching_record_status_is_not_a_fault():
    assert state_of(fed(status(arm_status=codec.ArmStatus.TEACHING_RECORD))).faults == {ArmFault.FEEDBACK_STALE}


def test_error_code_bits_flag_angle_limit_and_communication_separately():
    angle = state_of(fed(status(err_code=0x2000))).faults  # byte 6 bit 5: joint 6 past its limit
    comm = state_of(fed(status(err_code=0x0001))).faults  # byte 7 bit 0: joint 1 not answering
    assert ArmFault.JOINT_ANGLE_LIMIT in angle and ArmFault.JOINT_COMMUNICATION not in angle
    assert ArmFault.JOINT_COMMUNICATION in comm and ArmFault.JOINT_ANGLE_LIMIT not in comm


def test_enabled_only_when_all_six_drivers_report_enabled():
    five = [codec.encode_low_speed(j, codec.FOC_DRIVER_ENABLED) for j in range(1, 6)]
    assert not state_of(fed(*five)).enabled
    assert not state_of(fed(*five, codec.encode_low_speed(6, 0))).enabled
    assert state_of(fed(*five, codec.encode_low_speed(6, codec.FOC_DRIVER_ENABLED))).enabled


def test_driver_and_gripper_status_bits_become_faults():
    faults = state_of(
        fed(codec.encode_low_speed(4, codec.FOC_DRIVER_ENABLED | 0b10), codec.encode_gripper_feedback(0.0, 0, 0b100))
    ).faults
    assert {ArmFault.OVER_TEMPERATURE, ArmFault.GRIPPER_FAULT} <= faults


def test_malformed_frames_are_counted_and_dropped():
    feedback = fed(*codec.encode_joint_feedback(np.full(6, 0.5)))
    feedback.apply(codec.PiperCanId.JOINT_FEEDBACK_12, b"\x00\x01\x02", 2_000)
    assert feedback.dropped_frames == 1
    np.testing.assert_allclose(state_of(feedback).joint_positions, np.full(6, 0.5), atol=1e-5)


def test_state_arrays_are_read_only_snapshots():
    state = state_of(fed(*codec.encode_joint_feedback(np.zeros(6))))
    with pytest.raises(ValueError, match="read-only"):
        state.joint_positions[0] = 1.0
