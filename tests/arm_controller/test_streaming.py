"""Online jerk-limited following of streamed joint targets."""

import numpy as np
import pytest

from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.limits import PlanningLimits
from services.arm_controller.streaming import JerkLimitedFollower

DT = 1.0 / 200.0
LIMITS = PlanningLimits()


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics.default()


def _run(follower: JerkLimitedFollower, target: np.ndarray, ticks: int) -> np.ndarray:
    return np.array([np.concatenate(follower.step(target)) for _ in range(ticks)])


def test_follower_reaches_a_step_target_within_limits(kin: ArmKinematics) -> None:
    q0 = np.array([0.0, 1.2, -1.0, 0.0, 0.6, 0.0])
    target = q0 + np.array([0.4, -0.2, 0.3, 0.1, -0.2, 0.5])
    follower = JerkLimitedFollower(LIMITS, kin.lower, kin.upper, DT, q0)
    states = _run(follower, target, 800)
    q, dq, ddq = states[:, :6], states[:, 6:12], states[:, 12:]
    np.testing.assert_allclose(q[-1], target, atol=1e-9)
    np.testing.assert_allclose(dq[-1], 0.0, atol=1e-9)
    assert np.all(np.abs(dq) <= np.array(LIMITS.v_max) * (1 + 1e-9))
    assert np.all(np.abs(ddq) <= np.array(LIMITS.a_max) * (1 + 1e-9))
    # First step from rest: the jerk limit bounds how fast acceleration can build.
    assert np.all(np.abs(ddq[0]) <= np.array(LIMITS.j_max) * DT * (1 + 1e-9))


def test_follower_clips_targets_to_the_joint_limits(kin: ArmKinematics) -> None:
    q0 = np.array([0.0, 1.2, -1.0, 0.0, 1.1, 0.0])
    follower = JerkLimitedFollower(LIMITS, kin.lower, kin.upper, DT, q0)
    target = q0.copy()
    target[4] = 3.0  # j5 stops at 1.22
    q_end = _run(follower, target, 400)[-1, :6]
    assert q_end[4] == pytest.approx(kin.upper[4], abs=1e-9)


def test_reset_restarts_from_the_measured_state(kin: ArmKinematics) -> None:
    q0 = np.array([0.0, 1.2, -1.0, 0.0, 0.6, 0.0])
    follower = JerkLimitedFollower(LIMITS, kin.lower, kin.upper, DT, q0)
    _run(follower, q0 + 0.3, 50)
    q1 = np.array([0.1, 1.0, -0.8, 0.0, 0.5, 0.2])
    follower.reset(q1)
    q, dq, _ = follower.step(q1)
    np.testing.assert_allclose(q, q1, atol=1e-12)
    np.testing.assert_allclose(dq, 0.0, atol=1e-12)


def test_follower_refuses_non_finite_targets(kin: ArmKinematics) -> None:
    follower = JerkLimitedFollower(LIMITS, kin.lower, kin.upper, DT, np.zeros(6))
    with pytest.raises(ValueError, match="target q"):
        follower.step(np.full(6, np.nan))
