"""The piper backend against a fake PiPER on python-can's virtual bus: connect, move, grip, e-stop, clean up."""

import sys
import threading
import uuid

import numpy as np
import pytest

from services.arm_controller.drivers import (
    ArmConnectionError,
    ArmFault,
    ArmMode,
    ArmNotConnectedError,
    ArmRole,
    ArmStateError,
    BackendUnavailableError,
    PiperArm,
    PiperArmConfig,
)
from services.arm_controller.drivers.piper_fake import FakePiper, FrameRecorder

Q_TARGET = np.array([0.4, 0.6, -0.5, 0.3, -0.2, 0.8])
TOLERANCE_RAD = 1e-4  # feedback resolution is 0.001° ≈ 1.7e-5 rad


@pytest.fixture
def channel() -> str:
    return f"piper-test-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def fake(channel):
    with FakePiper(channel) as fake:
        yield fake


@pytest.fixture
def slave(fake, channel):
    arm = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel, speed_percent=100))
    arm.connect()
    yield arm
    arm.disconnect()


@pytest.fixture
def moving_slave(slave):
    slave.enable()
    slave.set_mode(ArmMode.POSITION)
    return slave


def wait_for_state(arm, fake, predicate, cycles=400):
    """Poll once per fake feedback cycle until `predicate(state)` holds."""
    for _ in range(cycles):
        state = arm.read_state()
        if predicate(state):
            return state
        fake.wait_cycles(1)
    raise AssertionError(f"arm state never matched after {cycles} feedback cycles; last: {state}")


def test_connect_reads_the_fake_pose_idle_and_disabled(channel):
    q0 = np.array([0.1, 0.2, -0.3, 0.0, 0.1, -0.1])
    with (
        FakePiper(channel, q0=q0),
        PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel)) as arm,
    ):
        state = arm.read_state()
    np.testing.assert_allclose(state.joint_positions, q0, atol=TOLERANCE_RAD)
    assert state.mode is ArmMode.IDLE
    assert not state.enabled


def test_state_is_stamped_by_the_injected_clock(fake, channel):
    config = PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel)
    with PiperArm(config, clock=lambda: 1_700_000_000_123_456_789) as arm:
        assert arm.read_state().stamp_ns == 1_700_000_000_123_456_789


def test_enable_and_position_mode_are_reported_back(slave, fake):
    slave.enable()
    slave.set_mode(ArmMode.POSITION)
    state = slave.read_state()
    assert state.enabled
    assert state.mode is ArmMode.POSITION


def test_commanded_joints_are_reached_and_read_back_through_feedback(moving_slave, fake):
    moving_slave.command_joints(Q_TARGET)
    state = wait_for_state(moving_slave, fake, lambda s: np.allclose(s.joint_positions, Q_TARGET, atol=TOLERANCE_RAD))
    assert ArmFault.FEEDBACK_STALE not in state.faults
    np.testing.assert_allclose(fake.joint_positions(), Q_TARGET, atol=TOLERANCE_RAD)


def test_motion_is_rate_bounded_and_reports_velocity(moving_slave, fake):
    moving_slave.command_joints(Q_TARGET)
    state = wait_for_state(moving_slave, fake, lambda s: np.any(np.abs(s.joint_velocities) > 0))
    assert np.all(np.abs(state.joint_velocities) <= 3.0 + 1e-3)  # fake's 100 % joint speed
    assert not np.allclose(state.joint_positions, Q_TARGET, atol=TOLERANCE_RAD)


def test_gripper_opening_is_commanded_and_read_back(moving_slave, fake, channel):
    with FrameRecorder(channel) as recorder:
        moving_slave.command_gripper(0.05, 0.2)
        assert recorder.frames()[-1].data == bytes.fromhex("00 00 C3 50 03 E8 01 00")  # 50 000 µm, 1 000 effort
    wait_for_state(moving_slave, fake, lambda s: abs(s.gripper_opening_m - 0.05) < 1e-6)


def test_emergency_stop_halts_motion_reports_it_and_refuses_commands(moving_slave, fake, channel):
    moving_slave.command_joints(Q_TARGET)
    wait_for_state(moving_slave, fake, lambda s: np.any(np.abs(s.joint_velocities) > 0))
    moving_slave.emergency_stop()
    wait_for_state(moving_slave, fake, lambda s: ArmFault.EMERGENCY_STOP in s.faults)
    held = fake.joint_positions()
    fake.wait_cycles(10)
    np.testing.assert_array_equal(fake.joint_positions(), held)
    assert not np.allclose(held, Q_TARGET, atol=TOLERANCE_RAD)
    with FrameRecorder(channel) as recorder:
        with pytest.raises(ArmStateError, match="emergency-stopped"):
            moving_slave.command_joints(Q_TARGET)
        with pytest.raises(ArmStateError, match="resume"):
            moving_slave.set_mode(ArmMode.POSITION)
        assert recorder.frames() == []


def test_resume_clears_the_stop_and_needs_enable_and_mode_again(moving_slave, fake):
    moving_slave.emergency_stop()
    wait_for_state(moving_slave, fake, lambda s: ArmFault.EMERGENCY_STOP in s.faults)
    moving_slave.resume()
    state = wait_for_state(moving_slave, fake, lambda s: ArmFault.EMERGENCY_STOP not in s.faults)
    assert not state.enabled and state.mode is ArmMode.IDLE
    with pytest.raises(ArmStateError, match="disabled"):
        moving_slave.command_joints(Q_TARGET)
    moving_slave.enable()
    moving_slave.set_mode(ArmMode.POSITION)
    moving_slave.command_joints(Q_TARGET)
    wait_for_state(moving_slave, fake, lambda s: np.allclose(s.joint_positions, Q_TARGET, atol=TOLERANCE_RAD))


def test_disabled_or_idle_arm_refuses_commands_without_sending(slave, channel):
    with FrameRecorder(channel) as recorder:
        with pytest.raises(ArmStateError, match=r"disabled.*enable\(\)"):
            slave.command_joints(Q_TARGET)
        with pytest.raises(ArmStateError, match=r"enable\(\).*before set_mode"):
            slave.set_mode(ArmMode.POSITION)
        slave.enable()
        with pytest.raises(ArmStateError, match="idle mode"):
            slave.command_gripper(0.02, 0.5)
        assert recorder.ids() == [0x471]  # only the enable frame


def test_connect_without_an_arm_on_the_bus_fails_clearly_and_leaves_no_thread(channel):
    before = set(threading.enumerate())
    arm = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel, connect_timeout_s=0.05))
    with pytest.raises(ArmConnectionError, match=rf"no PiPER joint feedback .*virtual:{channel}"):
        arm.connect()
    assert not arm.is_connected
    assert set(threading.enumerate()) == before


def test_disconnect_stops_every_thread_and_further_use_is_refused(channel):
    before = set(threading.enumerate())
    fake = FakePiper(channel)
    fake.start()
    arm = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel))
    arm.connect()
    assert set(threading.enumerate()) - before  # reader and fake threads are running
    arm.disconnect()
    fake.stop()
    assert set(threading.enumerate()) == before
    with pytest.raises(ArmNotConnectedError, match="connect"):
        arm.read_state()
    with pytest.raises(ArmNotConnectedError):
        arm.emergency_stop()


def test_driver_reconnects_after_disconnect(fake, channel):
    arm = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel))
    for _ in range(2):
        arm.connect()
        assert arm.read_state().mode is ArmMode.IDLE
        arm.disconnect()


def test_missing_python_can_names_the_extra_to_install(channel, monkeypatch):
    monkeypatch.setitem(sys.modules, "can", None)
    arm = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel))
    with pytest.raises(BackendUnavailableError, match=r"python-can.*\[piper\]"):
        arm.connect()
