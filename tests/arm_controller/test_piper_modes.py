"""Master/slave modes: a teaching-input master refuses position commands, motion output accepts them."""

import uuid

import numpy as np
import pytest

from services.arm_controller.drivers import ArmMode, ArmRole, ArmStateError, PiperArm, PiperArmConfig
from services.arm_controller.drivers.piper_fake import FakePiper, FrameRecorder

Q_ASSIST = np.array([-0.3, 0.9, -0.8, 0.2, 0.4, -0.5])
TOLERANCE_RAD = 1e-4
JOINT_CTRL_IDS = {0x155, 0x156, 0x157}


@pytest.fixture
def channel() -> str:
    return f"piper-modes-{uuid.uuid4().hex[:8]}"


def connect(channel: str, role: ArmRole, **config) -> PiperArm:
    arm = PiperArm(PiperArmConfig(role=role, interface="virtual", channel=channel, speed_percent=100, **config))
    arm.connect()
    return arm


@pytest.fixture
def master_fake(channel):
    with FakePiper(channel, teaching_input=True) as fake:
        yield fake


@pytest.fixture
def master(master_fake, channel):
    arm = connect(channel, ArmRole.MASTER, master_runtime_motion_output=True)
    arm.enable()
    yield arm
    arm.disconnect()


def wait_until_at(arm, fake, q, cycles=400):
    for _ in range(cycles):
        if np.allclose(arm.read_state().joint_positions, q, atol=TOLERANCE_RAD):
            return
        fake.wait_cycles(1)
    raise AssertionError(f"arm never reached {q}; at {arm.read_state().joint_positions}")


def test_teaching_master_refuses_position_commands_before_sending(master, master_fake, channel):
    master.set_mode(ArmMode.TEACH)
    assert master.read_state().mode is ArmMode.TEACH
    with FrameRecorder(channel) as recorder:
        with pytest.raises(ArmStateError, match="teach mode.*switch it to motion_output"):
            master.command_joints(Q_ASSIST)
        assert recorder.frames() == []


def test_teaching_master_reports_the_pose_the_operator_moves_it_to(master, master_fake):
    master.set_mode(ArmMode.TEACH)
    master_fake.hand_guide(Q_ASSIST)
    wait_until_at(master, master_fake, Q_ASSIST)


def test_motion_output_master_accepts_and_follows_position_commands(master, master_fake, channel):
    master.set_mode(ArmMode.TEACH)
    with FrameRecorder(channel) as recorder:
        master.set_mode(ArmMode.MOTION_OUTPUT)
        assert recorder.frames()[0].data[0] == 0xFC  # 0x470 motion output first, then 0x151 CAN control
    assert master.read_state().mode is ArmMode.MOTION_OUTPUT
    master.command_joints(Q_ASSIST)
    wait_until_at(master, master_fake, Q_ASSIST)


def test_handing_back_to_teach_stops_accepting_commands(master, master_fake):
    master.set_mode(ArmMode.MOTION_OUTPUT)
    master.set_mode(ArmMode.TEACH)
    assert master.read_state().mode is ArmMode.TEACH
    with pytest.raises(ArmStateError, match="teach mode"):
        master.command_joints(Q_ASSIST)


def test_master_without_runtime_motion_output_cannot_be_driven(master_fake, channel):
    arm = connect(channel, ArmRole.MASTER)
    try:
        assert not arm.capabilities.can_drive_master
        arm.enable()
        with FrameRecorder(channel) as recorder:
            with pytest.raises(ArmStateError, match="can_drive_master is false"):
                arm.set_mode(ArmMode.MOTION_OUTPUT)
            assert recorder.frames() == []
    finally:
        arm.disconnect()


def test_firmware_that_needs_a_restart_is_detected_and_commands_stay_refused(channel):
    with FakePiper(channel, teaching_input=True, runtime_motion_output=False):
        arm = connect(channel, ArmRole.MASTER, master_runtime_motion_output=True, mode_timeout_s=0.05)
        try:
            arm.enable()
            arm.set_mode(ArmMode.TEACH)
            with pytest.raises(ArmStateError, match="still reports teach.*restart"):
                arm.set_mode(ArmMode.MOTION_OUTPUT)
            assert arm.commanded_mode is ArmMode.TEACH
            with pytest.raises(ArmStateError):
                arm.command_joints(Q_ASSIST)
        finally:
            arm.disconnect()


def test_capabilities_follow_role_and_config(channel):
    slave = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, channel=channel, master_runtime_motion_output=True))
    master = PiperArm(PiperArmConfig(role=ArmRole.MASTER, channel=channel, master_runtime_motion_output=True))
    assert slave.capabilities.modes == {ArmMode.IDLE, ArmMode.POSITION}
    assert not slave.capabilities.can_drive_master
    assert master.capabilities.modes == {ArmMode.IDLE, ArmMode.TEACH, ArmMode.MOTION_OUTPUT}
    assert master.capabilities.can_drive_master
    assert master.capabilities.joint_count == 6 and master.capabilities.has_gripper
    assert master.capabilities.command_rate_hz_max == 200.0


def test_roles_refuse_each_others_modes(channel):
    with FakePiper(channel):
        slave = connect(channel, ArmRole.SLAVE)
        try:
            slave.enable()
            with pytest.raises(ArmStateError, match="does not support mode teach"):
                slave.set_mode(ArmMode.TEACH)
        finally:
            slave.disconnect()
        master = connect(channel, ArmRole.MASTER, master_runtime_motion_output=True)
        try:
            master.enable()
            with pytest.raises(ArmStateError, match="does not support mode position"):
                master.set_mode(ArmMode.POSITION)
        finally:
            master.disconnect()
