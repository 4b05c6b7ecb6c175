"""Approach planning: trajectories within limits, refusals by reason, and braking stops."""

import msgspec
import numpy as np
import pytest

from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.limits import PlanningLimits
from services.arm_controller.planning import (
    ApproachPlanner,
    PlannedTrajectory,
    PlanRefusal,
    RefusalReason,
    tcp_target_position,
)
from services.arm_controller.top_down_ik import tool_yaw
from services.arm_controller.workspace import WorkspaceBox

DT = 1e-3
OBJECT = np.array([0.28, 0.10, 0.0])
APPROACH = np.array([0.0, 0.0, 0.06])


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics.default()


@pytest.fixture(scope="module")
def planner(kin: ArmKinematics) -> ApproachPlanner:
    return ApproachPlanner(kin, PlanningLimits())


@pytest.fixture(scope="module")
def q_start(kin: ArmKinematics) -> np.ndarray:
    q = kin.ik_top_down(np.array([0.22, -0.12, 0.08]), np.zeros(6))
    assert q is not None
    return q


def _planned(result: PlannedTrajectory | PlanRefusal) -> PlannedTrajectory:
    assert isinstance(result, PlannedTrajectory), f"expected a plan, got {result}"
    return result


def _refusal(result: PlannedTrajectory | PlanRefusal, reason: RefusalReason) -> PlanRefusal:
    assert isinstance(result, PlanRefusal), f"expected a {reason} refusal, got a plan"
    assert result.reason == reason, result.message
    return result


def _assert_within_limits(trajectory: PlannedTrajectory, limits: PlanningLimits) -> None:
    s = trajectory.sample(DT)
    v, a, j = (np.array(x) for x in (limits.v_max, limits.a_max, limits.j_max))
    assert np.all(np.abs(s.dq) <= v * (1 + 1e-9))
    assert np.all(np.abs(s.ddq) <= a * (1 + 1e-9))
    jerk = np.diff(s.ddq, axis=0) / np.diff(s.t)[:, None]
    assert np.all(np.abs(jerk) <= j * (1 + 1e-6))


def test_tcp_target_is_object_plus_approach_offset() -> None:
    np.testing.assert_allclose(tcp_target_position(OBJECT, APPROACH), [0.28, 0.10, 0.06])


def test_approach_respects_velocity_acceleration_and_jerk_limits(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    _assert_within_limits(_planned(planner.plan(q_start, OBJECT, APPROACH)), planner.limits)


def test_approach_starts_at_the_current_state_and_ends_at_rest_on_target(
    planner: ApproachPlanner, kin: ArmKinematics, q_start: np.ndarray
) -> None:
    plan = _planned(planner.plan(q_start, OBJECT, APPROACH))
    q0, dq0, _ = plan.at(0.0)
    np.testing.assert_allclose(q0, q_start, atol=1e-12)
    np.testing.assert_allclose(dq0, 0.0, atol=1e-12)
    q1, dq1, ddq1 = plan.at(plan.duration)
    np.testing.assert_allclose(dq1, 0.0, atol=1e-9)
    np.testing.assert_allclose(ddq1, 0.0, atol=1e-9)
    pose = kin.fk(q1)
    assert np.linalg.norm(pose[:3, 3] - (OBJECT + APPROACH)) < 1e-3
    assert pose[2, 2] < -np.cos(np.radians(1.0))
    np.testing.assert_allclose(plan.tcp_target, OBJECT + APPROACH)


def test_approach_from_rest_is_a_straight_joint_space_line(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    plan = _planned(planner.plan(q_start, OBJECT, APPROACH))
    direction = plan.q_goal - plan.q_start
    offsets = plan.sample(0.01).q - plan.q_start
    along = offsets @ direction / (direction @ direction)
    np.testing.assert_allclose(offsets, np.outer(along, direction), atol=1e-9)


def test_approach_from_a_moving_start_keeps_its_initial_velocity(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    dq = np.array([0.2, -0.1, 0.1, 0.0, 0.05, 0.0])
    plan = _planned(planner.plan(q_start, OBJECT, APPROACH, dq=dq))
    np.testing.assert_allclose(plan.at(0.0)[1], dq, atol=1e-12)
    _assert_within_limits(plan, planner.limits)


def test_requested_yaw_is_met_modulo_half_a_turn(
    planner: ApproachPlanner, kin: ArmKinematics, q_start: np.ndarray
) -> None:
    # yaw 0 is out of joint 6's reach here (see test_kinematics), yaw π is the same grasp and reachable.
    plan = _planned(planner.plan(q_start, OBJECT, APPROACH, yaw=0.0))
    yaw = tool_yaw(kin.fk(plan.q_goal)[:3, :3])
    assert abs(np.sin(yaw)) < 1e-3


def test_sample_spans_the_whole_trajectory_and_at_holds_the_ends(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    plan = _planned(planner.plan(q_start, OBJECT, APPROACH))
    s = plan.sample(0.05)
    assert s.t[0] == 0.0 and s.t[-1] == plan.duration
    assert np.all(np.diff(s.t) > 0)
    np.testing.assert_allclose(plan.at(-1.0)[0], plan.q_start)
    np.testing.assert_allclose(plan.at(plan.duration + 1.0)[0], plan.q_goal)
    with pytest.raises(ValueError, match="sample period"):
        plan.sample(0.0)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("object position", {"p_object": np.array([0.28, np.nan, 0.0])}),
        ("approach offset", {"d_approach": np.array([0.0, 0.06])}),
        ("current q", {"q": np.array([0.0, 1.0, -1.0, 0.0, np.inf, 0.0])}),
        ("current dq", {"dq": np.full(6, np.nan)}),
        ("yaw", {"yaw": float("nan")}),
    ],
)
def test_non_finite_or_malformed_input_is_refused_as_invalid_target(
    planner: ApproachPlanner, q_start: np.ndarray, field: str, kwargs: dict
) -> None:
    args = {"q": q_start, "p_object": OBJECT, "d_approach": APPROACH, **kwargs}
    refusal = _refusal(planner.plan(**args), RefusalReason.INVALID_TARGET)
    assert field in refusal.message


def test_start_outside_joint_limits_is_refused(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    q = q_start.copy()
    q[3] = 1.80  # firmware limit ±1.745
    refusal = _refusal(planner.plan(q, OBJECT, APPROACH), RefusalReason.JOINT_LIMITS)
    assert "current q4 = 1.8000 rad" in refusal.message


def test_overshoot_past_a_joint_limit_is_refused(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    q = q_start.copy()
    q[1] = 0.05
    dq = np.zeros(6)
    dq[1] = -1.0  # brakes over ≥ v²/2a = 0.25 rad, past q2's lower limit 0
    refusal = _refusal(planner.plan(q, OBJECT, APPROACH, dq=dq), RefusalReason.JOINT_LIMITS)
    assert "trajectory takes q2" in refusal.message


def test_target_too_high_for_top_down_is_refused_as_no_ik(kin: ArmKinematics, q_start: np.ndarray) -> None:
    planner = ApproachPlanner(kin, PlanningLimits(min_approach_clearance=0.0))  # approaches are never lowered
    refusal = _refusal(planner.plan(q_start, OBJECT, np.array([0.0, 0.0, 0.25])), RefusalReason.NO_IK)
    assert "(0.280, 0.100, 0.250)" in refusal.message


def test_an_approach_above_the_top_down_slab_is_lowered_to_the_highest_height_the_arm_reaches(
    planner: ApproachPlanner, kin: ArmKinematics, q_start: np.ndarray
) -> None:
    plan = _planned(planner.plan(q_start, OBJECT, np.array([0.0, 0.0, 0.25])))
    z = float(plan.tcp_target[2])
    assert OBJECT[2] + 0.03 <= z < 0.25 and np.allclose(plan.tcp_target[:2], OBJECT[:2])
    assert kin.ik_top_down(np.array([*OBJECT[:2], z + 0.01]), q_start) is None  # one step higher: out of reach
    assert np.allclose(kin.fk(plan.sample(0.05).q[-1])[:3, 3], plan.tcp_target, atol=2e-3)


def test_an_approach_out_of_reach_even_at_the_minimum_clearance_is_refused_saying_so(
    planner: ApproachPlanner, q_start: np.ndarray
) -> None:
    far = np.array([0.50, 0.10, 0.0])
    refusal = _refusal(planner.plan(q_start, far, np.array([0.0, 0.0, 0.10])), RefusalReason.NO_IK)
    assert "nor down to z = 0.030 m" in refusal.message


def test_target_outside_the_workspace_box_is_refused(kin: ArmKinematics, q_start: np.ndarray) -> None:
    planner = ApproachPlanner(kin, PlanningLimits(workspace=WorkspaceBox(x_min=0.30)))
    refusal = _refusal(planner.plan(q_start, OBJECT, APPROACH), RefusalReason.WORKSPACE)
    assert "x = 0.280" in refusal.message


def test_target_below_the_table_clearance_is_refused(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    refusal = _refusal(planner.plan(q_start, OBJECT, np.zeros(3)), RefusalReason.WORKSPACE)
    assert "table clearance" in refusal.message


def test_path_leaving_the_workspace_box_is_refused(kin: ArmKinematics) -> None:
    # Start and goal at x = 0.30, r = 0.36; the joint-1 sweep between them swings the TCP out to x = 0.36.
    planner = ApproachPlanner(kin, PlanningLimits(workspace=WorkspaceBox(x_max=0.33)))
    q = kin.ik_top_down(np.array([0.30, -0.20, 0.05]), np.zeros(6))
    assert q is not None
    refusal = _refusal(planner.plan(q, np.array([0.30, 0.20, 0.0]), APPROACH), RefusalReason.WORKSPACE)
    assert "TCP path at t =" in refusal.message
    assert "x = " in refusal.message


def test_the_same_sweep_is_planned_inside_a_wider_box(planner: ApproachPlanner, kin: ArmKinematics) -> None:
    q = kin.ik_top_down(np.array([0.30, -0.20, 0.05]), np.zeros(6))
    assert q is not None
    _planned(planner.plan(q, np.array([0.30, 0.20, 0.0]), APPROACH))


def test_stop_brings_velocity_to_zero_within_limits(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    approach = _planned(planner.plan(q_start, OBJECT, APPROACH))
    q, dq, ddq = approach.at(approach.duration / 2)
    assert np.max(np.abs(dq)) > 0.1
    stop = planner.stop(q, dq, ddq)
    np.testing.assert_allclose(stop.at(0.0)[1], dq, atol=1e-12)
    _, dq_end, ddq_end = stop.at(stop.duration)
    np.testing.assert_allclose(dq_end, 0.0, atol=1e-9)
    np.testing.assert_allclose(ddq_end, 0.0, atol=1e-9)
    _assert_within_limits(stop, planner.limits)
    assert stop.duration < approach.duration


def test_stop_from_over_speed_still_ends_at_rest(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    dq = 1.5 * np.array(planner.limits.v_max)
    stop = planner.stop(q_start, dq)
    np.testing.assert_allclose(stop.at(stop.duration)[1], 0.0, atol=1e-9)
    assert np.all(np.abs(stop.sample(DT).ddq) <= np.array(planner.limits.a_max) * (1 + 1e-9))


def test_stop_refuses_a_non_finite_state(planner: ApproachPlanner, q_start: np.ndarray) -> None:
    with pytest.raises(ValueError, match="cannot plan a stop: dq"):
        planner.stop(q_start, np.full(6, np.nan))


def test_limits_decode_from_config_and_name_bad_fields() -> None:
    limits = msgspec.convert({"v_max": [0.5] * 6, "workspace": {"z_max": 0.4}}, PlanningLimits)
    assert limits.v_max == (0.5,) * 6 and limits.workspace.z_max == 0.4
    with pytest.raises(msgspec.ValidationError, match="a_max for j3"):
        msgspec.convert({"a_max": [2.0, 2.0, -1.0, 2.0, 2.0, 2.0]}, PlanningLimits)
    with pytest.raises(msgspec.ValidationError, match="a_max has 6 values but v_max has 5"):
        msgspec.convert({"v_max": [1.0] * 5}, PlanningLimits)
    with pytest.raises(msgspec.ValidationError, match="workspace x"):
        msgspec.convert({"workspace": {"x_min": 0.5, "x_max": 0.4}}, PlanningLimits)
    with pytest.raises(msgspec.ValidationError, match="unknown field"):
        msgspec.convert({"vmax": [1.0] * 6}, PlanningLimits)


def test_planner_refuses_limits_for_another_joint_count(kin: ArmKinematics) -> None:
    limits = PlanningLimits(v_max=(1.0,) * 7, a_max=(2.0,) * 7, j_max=(10.0,) * 7)
    with pytest.raises(ValueError, match="7 joints"):
        ApproachPlanner(kin, limits)
