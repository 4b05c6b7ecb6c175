"""Minimum-jerk segments and the operator's hands: reach structure, endpoints, errors made physically, rates."""

from __future__ import annotations

import numpy as np
import pytest
from msgspec.structs import replace

from services.arm_controller.kinematics import ArmKinematics
from sim.operator.config import load_operator_config
from sim.operator.errors import error_probability
from sim.operator.hands import HandsPlanner, Reach
from sim.operator.minjerk import MinJerkSegment, Track
from sim.operator.traits import OperatorTraits

CONFIG = load_operator_config()
KIN = ArmKinematics.default()
OPERATOR = OperatorTraits("P01", 70.0, 1.0, 14.0, 0.01, 1.0, 1.0, 1.0, 1.0, 0.1)
PICK = np.array([0.28, 0.05, 0.02])
PLACE = np.array([0.22, -0.12, 0.04])
TOL = CONFIG.hands.grasp_tolerance_m


def planner(seed: int = 0, only: str | None = None, traits: OperatorTraits = OPERATOR) -> HandsPlanner:
    """A planner that never errs, or always makes the error `only`."""
    base = {k: (1.0 if k == only else 0.0) for k in CONFIG.errors.base}
    errors = replace(CONFIG.errors, base=base, max_prob=1.0)
    return HandsPlanner(traits, np.random.default_rng(seed), CONFIG.hands, errors, KIN)


def tcp(x: np.ndarray) -> np.ndarray:
    return KIN.fk(x[:6])[:3, 3]


def segment(plan, label: str, last: bool = False) -> MinJerkSegment:
    found = [s for s in plan.track.segments if s.label == label]
    return found[-1 if last else 0]


def test_min_jerk_segment_starts_and_ends_at_rest_on_its_endpoints():
    a, b = np.array([0.0, 1.0, -1.0]), np.array([0.5, 0.2, -0.4])
    seg = MinJerkSegment(2.0, 1.5, a, b)
    for t, where in ((2.0, a), (3.5, b), (1.0, a), (9.0, b)):
        x, v = seg.at(t)
        np.testing.assert_allclose(x, where, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
    mid, v_mid = seg.at(2.75)
    np.testing.assert_allclose(mid, (a + b) / 2, atol=1e-12)
    np.testing.assert_allclose(v_mid, 1.875 * (b - a) / 1.5)  # peak speed of a minimum-jerk move
    xs = np.array([seg.at(t)[0][0] for t in np.linspace(2.0, 3.5, 50)])
    assert np.all(np.diff(xs) >= 0)


def test_a_reach_with_the_object_already_in_the_hand_carries_it_without_opening_first():
    # after an assist took the pair over mid-carry, the hand replans from where it was left, still closed
    hands = planner(only="misgrasp")  # a misgrasp needs a grasp: none is made
    hands.sync(0.0, "left", np.asarray(CONFIG.hands.rest_q), CONFIG.hands.closed_m)
    plan = hands.plan(0.0, Reach("left", tcp(hands.pose("left", 0.0)), PLACE, held=True), difficulty=0.5, adverse=False)
    assert plan.error is None
    labels = [s.label for s in plan.track.segments]
    assert "close" not in labels and "approach" not in labels and labels.index("open") > labels.index("carry")
    before_open = plan.track.segments[: labels.index("open")]
    assert all(seg.start[6] == seg.end[6] == CONFIG.hands.closed_m for seg in before_open)
    place_at = tcp(segment(plan, "open").end)
    assert np.linalg.norm(place_at[:2] - PLACE[:2]) <= 0.5 * CONFIG.hands.place_tolerance_m


def test_track_refuses_gaps_and_holds_its_ends():
    a, b, c = np.zeros(2), np.ones(2), np.full(2, 3.0)
    with pytest.raises(ValueError, match="does not continue"):
        Track([MinJerkSegment(0.0, 1.0, a, b, "one"), MinJerkSegment(1.5, 1.0, b, c, "two")])
    track = Track([MinJerkSegment(0.0, 1.0, a, b, "one"), MinJerkSegment(1.0, 1.0, b, c, "two")])
    assert track.at(-5.0)[2] == "one" and track.at(1.2)[2] == "two"
    np.testing.assert_allclose(track.at(99.0)[0], c)


def test_a_clean_reach_grasps_at_the_object_and_releases_at_the_goal():
    hands = planner()
    start = hands.pose("left", 0.0)
    np.testing.assert_allclose(start[:6], CONFIG.hands.rest_q)
    plan = hands.plan(0.0, Reach("left", PICK, PLACE), difficulty=0.5, adverse=False)
    assert plan.error is None
    labels = [s.label for s in plan.track.segments]
    order = ["approach", "descend", "close", "lift", "carry", "descend", "open", "retreat"]
    assert [lab for lab in labels if lab in order] == order
    close, release = segment(plan, "close"), segment(plan, "open")
    grasp_at, place_at = tcp(close.end), tcp(release.end)
    assert np.linalg.norm(grasp_at[:2] - PICK[:2]) <= 0.5 * TOL and grasp_at[2] == pytest.approx(PICK[2], abs=1e-4)
    assert np.linalg.norm(place_at[:2] - PLACE[:2]) <= 0.5 * CONFIG.hands.place_tolerance_m
    assert close.end[6] == CONFIG.hands.closed_m and release.end[6] == CONFIG.hands.open_m
    assert tcp(plan.track.end)[2] > PLACE[2] + CONFIG.hands.min_clearance_m - 1e-6
    assert not hands.busy("left", plan.t_end_s) and hands.busy("left", plan.t_end_s - 0.1)


def test_commands_carry_both_pairs_with_the_idle_one_at_rest_and_flag_precision_work():
    hands = planner()
    plan = hands.plan(0.0, Reach("right", PICK, PLACE), difficulty=0.5, adverse=False)
    t0, t1 = plan.precision_spans[0]
    cmd = hands.command(0.5 * (t0 + t1))
    assert set(cmd.q) == {"left", "right"} and cmd.q["right"].shape == (6,)
    assert cmd.precision("right") and not cmd.precision("left")
    np.testing.assert_allclose(cmd.q["left"], CONFIG.hands.rest_q, atol=5 * CONFIG.hands.noise_rad)
    moving = hands.command(segment(plan, "approach").t0_s + 0.5 * segment(plan, "approach").duration_s)
    assert moving.joint_speed["right"] > 0.05 and moving.joint_speed["left"] == 0.0
    assert hands.command(plan.t_end_s + 1.0).phase["right"] == "hold"


def test_a_misgrasp_closes_beyond_the_grasp_tolerance_and_ends_the_reach():
    for seed in range(10):
        plan = planner(seed, only="misgrasp").plan(0.0, Reach("left", PICK, PLACE), difficulty=1.0, adverse=True)
        assert plan.error == "misgrasp"
        offset = np.linalg.norm(tcp(segment(plan, "close").end)[:2] - PICK[:2])
        lo, hi = CONFIG.hands.error_offset
        assert lo * TOL - 1e-4 <= offset <= hi * TOL + 1e-4
        assert "carry" not in [s.label for s in plan.track.segments]


def test_a_drop_opens_the_gripper_mid_carry():
    plan = planner(only="drop").plan(0.0, Reach("left", PICK, PLACE), difficulty=1.0, adverse=False)
    assert plan.error == "drop"
    where = tcp(segment(plan, "drop").end)
    assert np.linalg.norm(where[:2] - PICK[:2]) > 0.05 and np.linalg.norm(where[:2] - PLACE[:2]) > 0.05
    assert plan.track.end[6] == CONFIG.hands.open_m


def test_a_misplacement_releases_beyond_the_place_tolerance():
    plan = planner(only="misplacement").plan(0.0, Reach("left", PICK, PLACE), difficulty=1.0, adverse=False)
    offset = np.linalg.norm(tcp(segment(plan, "open").end)[:2] - PLACE[:2])
    assert offset > CONFIG.hands.error_offset[0] * CONFIG.hands.place_tolerance_m - 1e-4


def test_a_holding_reach_keeps_the_object_closed_at_the_goal():
    plan = planner().plan(0.0, Reach("left", PICK, PLACE, release=False), difficulty=0.7, adverse=False)
    assert plan.track.end[6] == CONFIG.hands.closed_m
    np.testing.assert_allclose(tcp(plan.track.end)[:2], PLACE[:2], atol=0.5 * TOL)


def test_adverse_operators_hesitate_longer_and_skilled_ones_move_faster():
    def mean_time(adverse: bool, skill: float) -> float:
        traits = OperatorTraits("P", 70.0, 1.0, 14.0, 0.01, 1.0, 1.0, skill, 1.0, 0.1)
        hands = planner(3, traits=traits)
        return np.mean([hands.plan(0.0, Reach("left", PICK, PLACE), difficulty=0.5, adverse=adverse).t_end_s
                        for _ in range(30)])  # fmt: skip

    assert mean_time(True, 1.0) > 1.1 * mean_time(False, 1.0)
    assert mean_time(False, 1.4) < 0.85 * mean_time(False, 1.0)


def test_error_rates_rise_with_difficulty_adverse_state_and_fatigue_and_fall_with_skill():
    e = CONFIG.errors
    for kind in ("misgrasp", "drop", "misplacement"):
        p = error_probability(kind, 0.3, False, 1.0, e)
        assert error_probability(kind, 1.0, False, 1.0, e) > p
        assert error_probability(kind, 0.3, True, 1.0, e) > p
        assert error_probability(kind, 0.3, False, 1.0, e, fatigue=1.0) > p
        assert error_probability(kind, 0.3, False, 1.4, e) < p


def test_drawn_reach_errors_are_more_frequent_when_hard_and_adverse():
    hands = HandsPlanner(OPERATOR, np.random.default_rng(11), CONFIG.hands, CONFIG.errors, KIN)

    def rate(difficulty: float, adverse: bool) -> float:
        plans = [
            hands.plan(0.0, Reach("left", PICK, PLACE), difficulty=difficulty, adverse=adverse) for _ in range(150)
        ]
        return np.mean([p.error is not None for p in plans])

    easy, hard = rate(0.0, False), rate(1.0, False)
    assert hard > easy + 0.1
    assert rate(1.0, True) > hard + 0.1


def test_an_unreachable_object_is_refused_with_the_point():
    with pytest.raises(ValueError, match="outside the top-down reach"):
        planner().plan(0.0, Reach("left", np.array([0.9, 0.0, 0.02]), PLACE), difficulty=0.5, adverse=False)


def test_a_plan_is_deterministic_for_a_seed_and_syncs_after_an_assist():
    a = planner(4).plan(0.0, Reach("left", PICK, PLACE), difficulty=0.5, adverse=False)
    b = planner(4).plan(0.0, Reach("left", PICK, PLACE), difficulty=0.5, adverse=False)
    assert [s.duration_s for s in a.track.segments] == [s.duration_s for s in b.track.segments]
    hands = planner(4)
    q = np.array(KIN.ik_top_down(PICK + np.array([0.0, 0.0, 0.05]), np.array(CONFIG.hands.rest_q)))
    hands.sync(10.0, "left", q, 0.07)
    np.testing.assert_allclose(hands.pose("left", 10.5)[:6], q)
    back = hands.go_rest(11.0, "left")
    np.testing.assert_allclose(back.track.end[:6], CONFIG.hands.rest_q)
