"""The fake PiPER answers raw documented frames the way the real arm does (no driver in between)."""

import uuid

import can
import numpy as np
import pytest

from services.arm_controller.drivers import piper_codec as codec
from services.arm_controller.drivers.piper_fake import FakePiper

TARGET = np.array([0.2, 0.4, -0.3, 0.1, 0.1, -0.2])


@pytest.fixture
def channel() -> str:
    return f"piper-fake-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def bus(channel):
    bus = can.Bus(interface="virtual", channel=channel)
    yield bus
    bus.shutdown()


def send(bus, *frames: codec.CanFrame) -> None:
    for frame in frames:
        bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))


def start_moving(bus, target=TARGET) -> None:
    send(
        bus,
        codec.encode_motor_enable(True),
        codec.encode_motion_ctrl_2(codec.CtrlMode.CAN, codec.MoveMode.J, 100),
        *codec.encode_joint_ctrl(target),
    )


def latest_status(bus) -> codec.StatusFeedback:
    status = None
    while (msg := bus.recv(timeout=0)) is not None:
        if msg.arbitration_id == codec.PiperCanId.STATUS_FEEDBACK:
            status = codec.decode_status(bytes(msg.data))
    assert status is not None, "no 0x2A1 status frame on the bus"
    return status


def wait_until_at(fake, target, cycles=400) -> None:
    for _ in range(cycles):
        if np.allclose(fake.joint_positions(), target, atol=1e-4):
            return
        fake.wait_cycles(1)
    raise AssertionError(f"fake never reached {target}; at {fake.joint_positions()}")


def test_every_cycle_emits_status_joint_gripper_and_driver_feedback(channel, bus):
    with FakePiper(channel) as fake:
        fake.wait_cycles(2)
    ids = set()
    while (msg := bus.recv(timeout=0)) is not None:
        ids.add(msg.arbitration_id)
    expected = {0x2A1, 0x2A5, 0x2A6, 0x2A7, 0x2A8, *range(0x251, 0x257), *range(0x261, 0x267)}
    assert ids == expected


def test_enabled_can_mode_arm_moves_to_joint_targets(channel, bus):
    with FakePiper(channel) as fake:
        start_moving(bus)
        wait_until_at(fake, TARGET)


def test_teaching_input_arm_ignores_joint_commands_until_set_to_motion_output(channel, bus):
    with FakePiper(channel, teaching_input=True) as fake:
        start_moving(bus)
        fake.wait_cycles(10)
        np.testing.assert_array_equal(fake.joint_positions(), np.zeros(6))
        assert latest_status(bus).ctrl_mode == codec.CtrlMode.LINKAGE_TEACHING_INPUT
        send(bus, codec.encode_master_slave(codec.Linkage.MOTION_OUTPUT))
        start_moving(bus)
        wait_until_at(fake, TARGET)


def test_firmware_without_runtime_switch_stays_a_teaching_input(channel, bus):
    with FakePiper(channel, teaching_input=True, runtime_motion_output=False) as fake:
        send(bus, codec.encode_master_slave(codec.Linkage.MOTION_OUTPUT))
        start_moving(bus)
        fake.wait_cycles(10)
        np.testing.assert_array_equal(fake.joint_positions(), np.zeros(6))
        assert latest_status(bus).ctrl_mode == codec.CtrlMode.LINKAGE_TEACHING_INPUT


def test_estop_freezes_the_arm_and_is_reported_in_status(channel, bus):
    with FakePiper(channel) as fake:
        start_moving(bus)
        fake.wait_cycles(3)
        send(bus, codec.encode_motion_ctrl_1(codec.EStop.STOP))
        fake.wait_cycles(1)
        held = fake.joint_positions()
        send(bus, *codec.encode_joint_ctrl(-TARGET))
        fake.wait_cycles(10)
        np.testing.assert_array_equal(fake.joint_positions(), held)
        assert latest_status(bus).arm_status == codec.ArmStatus.EMERGENCY_STOP


def test_out_of_limit_target_is_refused_with_status_0x04(channel, bus):
    with FakePiper(channel) as fake:
        start_moving(bus, target=np.array([0.0, -0.5, 0.0, 0.0, 0.0, 0.0]))  # j2 below 0
        fake.wait_cycles(5)
        np.testing.assert_array_equal(fake.joint_positions(), np.zeros(6))
        assert latest_status(bus).arm_status == codec.ArmStatus.TARGET_EXCEEDS_LIMIT


def test_gripper_moves_toward_its_target(channel, bus):
    with FakePiper(channel) as fake:
        send(bus, codec.encode_gripper_ctrl(0.06, 1000))
        fake.wait_cycles(1)
        assert 0.0 < fake.gripper_opening_m() < 0.06
        for _ in range(400):
            if abs(fake.gripper_opening_m() - 0.06) < 1e-9:
                break
            fake.wait_cycles(1)
        assert fake.gripper_opening_m() == pytest.approx(0.06)


def test_only_a_teaching_input_can_be_hand_guided(channel):
    with FakePiper(channel) as fake, pytest.raises(RuntimeError, match="teaching-input"):
        fake.hand_guide(TARGET)
