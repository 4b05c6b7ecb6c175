"""PiPER frames are byte-exact per REFERENCE.md §Arms and identical to what piper_sdk encodes and decodes."""

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.arm_controller.drivers import PIPER_LIMITS
from services.arm_controller.drivers import piper_codec as codec


def test_joint_1_at_10_degrees_is_int32_10000_big_endian_in_bytes_0_to_3_of_0x155():
    frames = codec.encode_joint_ctrl([math.radians(10.0), math.radians(-10.0), 0, 0, 0, 0])
    assert frames[0].arbitration_id == 0x155
    assert frames[0].data[0:4] == bytes([0x00, 0x00, 0x27, 0x10])
    assert frames[0].data[4:8] == bytes([0xFF, 0xFF, 0xD8, 0xF0])  # −10 000 two's complement


def test_joints_3_to_6_go_in_0x156_and_0x157_in_order():
    q = [0, 0, math.radians(-90.0), math.radians(1.5), math.radians(-0.001), math.radians(120.0)]
    frames = codec.encode_joint_ctrl(q)
    assert [f.arbitration_id for f in frames] == [0x155, 0x156, 0x157]
    assert frames[1].data == (-90000).to_bytes(4, "big", signed=True) + (1500).to_bytes(4, "big", signed=True)
    assert frames[2].data == (-1).to_bytes(4, "big", signed=True) + (120000).to_bytes(4, "big", signed=True)


@pytest.mark.parametrize(
    ("frame", "expected_id", "expected_data"),
    [
        (codec.encode_motor_enable(True), 0x471, "07 02 00 00 00 00 00 00"),
        (codec.encode_motor_enable(False), 0x471, "07 01 00 00 00 00 00 00"),
        (codec.encode_motion_ctrl_1(codec.EStop.STOP), 0x150, "01 00 00 00 00 00 00 00"),
        (codec.encode_motion_ctrl_1(codec.EStop.RESUME), 0x150, "02 00 00 00 00 00 00 00"),
        (codec.encode_motion_ctrl_2(codec.CtrlMode.CAN, codec.MoveMode.J, 50), 0x151, "01 01 32 00 00 00 00 00"),
        (codec.encode_motion_ctrl_2(codec.CtrlMode.STANDBY, codec.MoveMode.J, 100), 0x151, "00 01 64 00 00 00 00 00"),
        (codec.encode_master_slave(codec.Linkage.TEACHING_INPUT), 0x470, "FA 00 00 00 00 00 00 00"),
        (codec.encode_master_slave(codec.Linkage.MOTION_OUTPUT), 0x470, "FC 00 00 00 00 00 00 00"),
        (codec.encode_gripper_ctrl(0.05, 1000), 0x159, "00 00 C3 50 03 E8 01 00"),
        (codec.encode_gripper_ctrl(0.0, 0, codec.GRIPPER_DISABLE), 0x159, "00 00 00 00 00 00 00 00"),
    ],
)
def test_command_frames_have_the_documented_bytes(frame, expected_id, expected_data):
    assert frame.arbitration_id == expected_id
    assert frame.data == bytes.fromhex(expected_data)


def test_status_frame_decodes_modes_estop_and_big_endian_error_code():
    status = codec.decode_status(bytes.fromhex("01 01 01 00 01 05 3F 02"))
    assert status.ctrl_mode == codec.CtrlMode.CAN
    assert status.arm_status == codec.ArmStatus.EMERGENCY_STOP
    assert status.mode_feed == codec.MoveMode.J
    assert status.motion_status == 1
    assert status.trajectory_num == 5
    assert status.err_code == 0x3F02
    assert status.err_code & codec.ERR_ANGLE_LIMIT_MASK  # byte 6: angle limits
    assert status.err_code & codec.ERR_COMMUNICATION_MASK == 0x02  # byte 7 bit 1: joint 2 not answering


def test_gripper_and_driver_feedback_decode_units():
    gripper = codec.decode_gripper_feedback(bytes.fromhex("00 01 24 F8 FF 38 40 00"))
    assert gripper == codec.GripperFeedback(opening_m=0.075, effort_raw=-200, status=0x40)
    high = codec.decode_high_speed(bytes.fromhex("FC 18 00 64 00 00 00 07"))
    assert high == codec.HighSpeedFeedback(speed_rad_s=-1.0, current_raw=100, position_raw=7)
    low = codec.decode_low_speed(bytes.fromhex("00 F0 00 1E E2 40 00 00"))
    assert low == codec.LowSpeedFeedback(
        voltage_raw=240, driver_temp_c=30, motor_temp_c=-30, foc_status=0x40, bus_current_raw=0
    )


@given(
    st.tuples(*(st.floats(lo, hi) for lo, hi in zip(PIPER_LIMITS.lower_rad, PIPER_LIMITS.upper_rad, strict=True))),
)
def test_joint_angles_survive_a_round_trip_to_within_half_a_millidegree(q):
    decoded = [angle for frame in codec.encode_joint_feedback(q) for angle in codec.decode_joint_pair(frame.data)]
    for sent, got in zip(q, decoded, strict=True):
        assert abs(got - sent) <= math.radians(0.0005) + 1e-12


def test_out_of_range_encodes_raise_instead_of_wrapping():
    with pytest.raises(struct.error):
        codec.encode_gripper_ctrl(0.05, 70000)


class TestAgainstPiperSdk:
    """The vendor's own parser (piper_sdk 0.6.2) produces and reads the same bytes."""

    @pytest.fixture(autouse=True)
    def sdk(self):
        pytest.importorskip("piper_sdk")
        can = pytest.importorskip("can")
        from piper_sdk.piper_msgs.msg_v2 import ArmMsgType, PiperMessage
        from piper_sdk.protocol.protocol_v2.piper_protocol_v2 import C_PiperParserV2

        self.can, self.types, self.parser, self.message = can, ArmMsgType, C_PiperParserV2(), PiperMessage

    def sdk_encode(self, msg) -> codec.CanFrame:
        tx = self.can.Message()
        assert self.parser.EncodeMessage(msg, tx)
        return codec.CanFrame(tx.arbitration_id, bytes(tx.data))

    def sdk_decode(self, frame: codec.CanFrame):
        msg = self.message()
        rx = self.can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False)
        assert self.parser.DecodeMessage(rx, msg)
        return msg

    def test_joint_commands_match(self):
        q = [math.radians(d) for d in (10.0, 45.5, -120.25, 3.0, -60.0, 119.999)]
        ours = codec.encode_joint_ctrl(q)
        msg = self.message()
        for j, angle in enumerate(q, start=1):
            setattr(msg.arm_joint_ctrl, f"joint_{j}", codec.rad_to_millidegrees(angle))
        kinds = (self.types.PiperMsgJointCtrl_12, self.types.PiperMsgJointCtrl_34, self.types.PiperMsgJointCtrl_56)
        for kind, frame in zip(kinds, ours, strict=True):
            msg.type_ = kind
            assert self.sdk_encode(msg) == frame

    def test_control_frames_match(self):
        msg = self.message()
        msg.type_ = self.types.PiperMsgMotorEnableDisableConfig
        msg.arm_motor_enable.motor_num, msg.arm_motor_enable.enable_flag = 7, 0x02
        assert self.sdk_encode(msg) == codec.encode_motor_enable(True)
        msg.type_ = self.types.PiperMsgMotionCtrl_1
        msg.arm_motion_ctrl_1.emergency_stop = 0x01
        assert self.sdk_encode(msg) == codec.encode_motion_ctrl_1(codec.EStop.STOP)
        msg.type_ = self.types.PiperMsgMotionCtrl_2
        ctrl = msg.arm_motion_ctrl_2
        ctrl.ctrl_mode, ctrl.move_mode, ctrl.move_spd_rate_ctrl, ctrl.mit_mode = 0x01, 0x01, 80, 0x00
        ctrl.residence_time, ctrl.installation_pos = 0, 0
        assert self.sdk_encode(msg) == codec.encode_motion_ctrl_2(codec.CtrlMode.CAN, codec.MoveMode.J, 80)
        msg.type_ = self.types.PiperMsgMasterSlaveModeConfig
        msg.arm_ms_config.linkage_config = 0xFC
        assert self.sdk_encode(msg) == codec.encode_master_slave(codec.Linkage.MOTION_OUTPUT)
        msg.type_ = self.types.PiperMsgGripperCtrl
        grip = msg.arm_gripper_ctrl
        grip.grippers_angle, grip.grippers_effort, grip.status_code, grip.set_zero = 62500, 2500, 0x01, 0
        assert self.sdk_encode(msg) == codec.encode_gripper_ctrl(0.0625, 2500)

    def test_feedback_we_emit_reads_back_through_the_sdk(self):
        q = [math.radians(d) for d in (-150.0, 180.0, -170.0, 100.0, -70.0, 120.0)]
        frames = codec.encode_joint_feedback(q)
        joints = [self.sdk_decode(f).arm_joint_feedback for f in frames]
        assert [joints[0].joint_1, joints[0].joint_2] == [-150000, 180000]
        assert [joints[1].joint_3, joints[1].joint_4] == [-170000, 100000]
        assert [joints[2].joint_5, joints[2].joint_6] == [-70000, 120000]
        status = self.sdk_decode(codec.encode_status(codec.StatusFeedback(0x06, 0x01, 0x01, 0, 1, 0, 0x0102)))
        assert status.arm_status_msgs.ctrl_mode == 0x06
        assert status.arm_status_msgs.arm_status == 0x01
        assert status.arm_status_msgs.err_status.joint_1_angle_limit
        assert status.arm_status_msgs.err_status.communication_status_joint_2
        gripper = self.sdk_decode(codec.encode_gripper_feedback(0.04, 300, codec.FOC_DRIVER_ENABLED)).gripper_feedback
        assert (gripper.grippers_angle, gripper.grippers_effort) == (40000, 300)
        assert gripper.foc_status.driver_enable_status
        high = self.sdk_decode(codec.encode_high_speed(3, -2.5)).arm_high_spd_feedback_3
        assert high.motor_speed == -2500
        low = self.sdk_decode(codec.encode_low_speed(6, codec.FOC_DRIVER_ENABLED)).arm_low_spd_feedback_6
        assert low.foc_status.driver_enable_status
