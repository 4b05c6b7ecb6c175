"""Every command is checked at the driver boundary: bad values are refused before any frame is sent."""

import math
import uuid

import numpy as np
import pytest

from services.arm_controller.drivers import (
    PIPER_LIMITS,
    ArmMode,
    ArmRole,
    CommandRejectedError,
    JointLimitError,
    JointLimits,
    NonFiniteCommandError,
    PiperArm,
    PiperArmConfig,
)
from services.arm_controller.drivers.piper_fake import FakePiper, FrameRecorder

LOWER = np.array([-2.618, 0.0, -2.967, -1.745, -1.22, -2.094])
UPPER = np.array([2.618, 3.14, 0.0, 1.745, 1.22, 2.094])
INSIDE = (LOWER + UPPER) / 2


def test_default_limits_are_the_piper_limits_from_the_reference():
    np.testing.assert_array_equal(PIPER_LIMITS.lower_rad, LOWER)
    np.testing.assert_array_equal(PIPER_LIMITS.upper_rad, UPPER)
    assert PIPER_LIMITS.gripper_max_m == 0.08


def test_limit_boundaries_are_accepted():
    PIPER_LIMITS.check_joints(LOWER)
    PIPER_LIMITS.check_joints(UPPER)
    assert PIPER_LIMITS.check_gripper(0.0, 0.0) == (0.0, 0.0)
    assert PIPER_LIMITS.check_gripper(0.08, 1.0) == (0.08, 1.0)


@pytest.mark.parametrize("joint", range(6))
@pytest.mark.parametrize("side", ["below", "above"])
def test_each_joint_outside_its_interval_is_refused_and_named(joint, side):
    q = INSIDE.copy()
    q[joint] = LOWER[joint] - 1e-3 if side == "below" else UPPER[joint] + 1e-3
    with pytest.raises(JointLimitError, match=rf"j{joint + 1} = .* rad is outside"):
        PIPER_LIMITS.check_joints(q)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_joints_are_refused_with_their_own_error(bad):
    q = INSIDE.copy()
    q[3] = bad
    with pytest.raises(NonFiniteCommandError, match="j4 is .*non-finite"):
        PIPER_LIMITS.check_joints(q)


def test_wrong_joint_count_is_refused():
    with pytest.raises(CommandRejectedError, match=r"shape \(5,\), need \(6,\)"):
        PIPER_LIMITS.check_joints(INSIDE[:5])


@pytest.mark.parametrize(
    ("opening", "effort", "error", "message"),
    [
        (0.081, 0.5, JointLimitError, "opening 0.0810 m is outside"),
        (-0.001, 0.5, JointLimitError, "opening"),
        (0.04, 1.5, JointLimitError, "effort 1.500 is outside"),
        (math.nan, 0.5, NonFiniteCommandError, "opening is nan"),
        (0.04, math.inf, NonFiniteCommandError, "effort is inf"),
    ],
)
def test_bad_gripper_commands_are_refused(opening, effort, error, message):
    with pytest.raises(error, match=message):
        PIPER_LIMITS.check_gripper(opening, effort)


def test_configured_limits_replace_the_defaults():
    tight = JointLimits(lower_rad=(-0.1,) * 6, upper_rad=(0.1,) * 6, gripper_max_m=0.05)
    with pytest.raises(JointLimitError, match="j1"):
        tight.check_joints(np.full(6, 0.2))
    with pytest.raises(JointLimitError):
        tight.check_gripper(0.06, 0.5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lower_rad": (0.0,) * 5}, "5 lower bounds but 6 upper"),
        ({"lower_rad": (1.0,) * 6, "upper_rad": (0.0,) * 6}, "j1 interval"),
        ({"gripper_max_m": 0.0}, "gripper_max_m"),
    ],
)
def test_inconsistent_limits_are_refused_at_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        JointLimits(**kwargs)


@pytest.fixture
def streaming_slave():
    channel = f"piper-limits-{uuid.uuid4().hex[:8]}"
    with FakePiper(channel) as fake:
        arm = PiperArm(PiperArmConfig(role=ArmRole.SLAVE, interface="virtual", channel=channel))
        arm.connect()
        arm.enable()
        arm.set_mode(ArmMode.POSITION)
        recorder = FrameRecorder(channel)
        yield arm, fake, recorder
        recorder.close()
        arm.disconnect()


@pytest.mark.parametrize(
    "q",
    [
        [math.nan, 0.5, -0.5, 0.0, 0.0, 0.0],
        [0.0, 0.5, -0.5, 0.0, 0.0, math.inf],
        [0.0, -0.01, -0.5, 0.0, 0.0, 0.0],
        [0.0, 0.5, 0.2, 0.0, 0.0, 0.0],
        [0.0, 0.5, -0.5, 0.0, 0.0],
    ],
)
def test_driver_sends_no_frame_for_a_refused_joint_command(streaming_slave, q):
    arm, fake, recorder = streaming_slave
    with pytest.raises(CommandRejectedError):
        arm.command_joints(np.array(q))
    assert recorder.frames() == []
    fake.wait_cycles(3)
    np.testing.assert_array_equal(fake.joint_positions(), np.zeros(6))


@pytest.mark.parametrize(("opening", "effort"), [(math.nan, 0.5), (0.09, 0.5), (0.04, -0.1)])
def test_driver_sends_no_frame_for_a_refused_gripper_command(streaming_slave, opening, effort):
    arm, _, recorder = streaming_slave
    with pytest.raises(CommandRejectedError):
        arm.command_gripper(opening, effort)
    assert recorder.frames() == []


def test_driver_sends_exactly_three_joint_frames_for_a_valid_command(streaming_slave):
    arm, _, recorder = streaming_slave
    arm.command_joints(INSIDE)
    assert recorder.ids() == [0x155, 0x156, 0x157]
