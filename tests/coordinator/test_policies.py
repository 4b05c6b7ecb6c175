"""The three policies on the in-process bus: scripted estimates, task events, arm states and targets."""

import random

import numpy as np
import pytest

from common import keys
from common.config import load_config
from services.coordinator.config import CoordinatorConfig
from services.coordinator.trigger import AdverseTrigger
from tests.coordinator.peers import OBJECT_XYZ, SITE, CoordinatorRig

NEAR = [OBJECT_XYZ[0], OBJECT_XYZ[1], OBJECT_XYZ[2] + 0.04]  # 4 cm above the object: inside the 6 cm radius
FAR = [OBJECT_XYZ[0] + 0.2, OBJECT_XYZ[1], OBJECT_XYZ[2] + 0.1]


def tcp_is_q(q):
    """An injected TCP source: the first three 'joint angles' are the TCP position."""
    return q[:3]


def config(*overrides: str) -> CoordinatorConfig:
    return load_config("deploy/config/coordinator.toml", CoordinatorConfig, list(overrides))


def triggered(rig: CoordinatorRig) -> list[int]:
    return [e.trigger_t_ns for e in rig.events if e.state == "triggered"]


def test_affect_policy_fires_exactly_when_the_trigger_does():
    rng = random.Random(7)
    rig = CoordinatorRig(config("affect.cooldown_s=2.0", "affect.hold_s=1.0", "affect.max_gap_s=0.25"))
    rig.start_trial()
    reference = AdverseTrigger(theta=0.5, hold_s=1.0, max_gap_s=0.25, cooldown_s=2.0)
    expected, t_first = [], None
    for _ in range(600):  # 75 s at 8 Hz: 1/8 s steps keep every comparison exact in binary floating point
        roll = rng.random()
        if roll < 0.03:
            rig.run(rng.choice([0.25, 0.375]))  # a dropped estimate: a gap at or just above g
            continue
        p = rng.choice([0.9, 0.8, 0.7, 0.6, 0.4]) if rng.random() < 0.85 else 0.5
        available = roll > 0.06
        t = rig.now()
        rig.estimates([p], available=available, period_s=0.125)
        if available:
            t_first = t if t_first is None else t_first
            if reference.update((t - t_first) / 1e9, p):
                expected.append(t)
    assert len(expected) >= 5  # the script exercises the rule, not only its silence
    assert triggered(rig) == expected


def test_an_estimate_whose_adverse_mass_rounds_past_1_is_the_strongest_evidence_not_a_gap():
    rig = CoordinatorRig()
    rig.start_trial()
    t0 = rig.now()
    rig.estimates([1.0000000596046448] * 11)  # float32 parts of a nearly all-adverse distribution, summed
    assert triggered(rig) == [t0 + 1_000_000_000]


def test_a_gap_of_exactly_g_and_a_hold_of_exactly_h_compare_exactly_at_decimal_periods():
    # estimates exactly 100 ms apart in ns, g = 0.1 s: every gap is g, none above it; H = 1.1 s fires at 1.1 s
    rig = CoordinatorRig(config("affect.max_gap_s=0.1", "affect.hold_s=1.1", "affect.cooldown_s=2.3"))
    rig.start_trial()
    t0 = rig.now()
    rig.estimates([0.9] * 60)
    fired = [round((t - t0) / 1e6) for t in triggered(rig)]
    assert fired == [1100, 3400, 5700]  # then every C = 2.3 s after it, exactly


def test_unavailable_estimates_are_no_evidence_even_when_adverse():
    rig = CoordinatorRig()
    rig.start_trial()
    rig.estimates([0.95] * 50, available=False)
    assert rig.events == []


def test_unavailable_span_longer_than_g_restarts_the_hold():
    rig = CoordinatorRig()
    rig.start_trial()
    rig.estimates([0.9] * 6)  # 0.5 s held
    rig.estimates([0.9] * 6, available=False)  # 0.7 s between available estimates > g = 0.5 s
    rig.estimates([0.9] * 10)  # 0.9 s of a new hold
    assert rig.events == []
    rig.estimates([0.9])
    assert triggered(rig) == [rig.now() - 100_000_000]


def test_unavailable_span_within_g_keeps_the_hold():
    rig = CoordinatorRig()
    rig.start_trial()
    t0 = rig.now()
    rig.estimates([0.9] * 4)
    rig.estimates([0.9] * 3, available=False)  # 0.4 s between available estimates ≤ g
    rig.estimates([0.9] * 5)
    assert triggered(rig) == [t0 + 1_000_000_000]  # H after the hold began, the unavailable span included


def test_group_a_never_assists():
    rig = CoordinatorRig(group="A", tcp=tcp_is_q)
    rig.start_trial()
    for _ in range(60):  # sustained adverse, lingering next to the target and failed grasps, all at once
        rig.target("red_block", "left", OBJECT_XYZ)
        rig.slave("left", [*NEAR, 0.0, 0.0, 0.0])
        rig.estimates([0.95])
    for _ in range(4):
        rig.task("error", pair="left", detail="misgrasp")
    assert rig.events == [] and rig.requests == [] and rig.perception.queries == []
    assert rig.core.policy_name == "manual"


def test_participant_override_takes_precedence_over_the_group():
    rig = CoordinatorRig(config("participants.P01='manual'"), group="C")
    rig.start_trial()
    rig.adverse(3.0)
    assert rig.events == [] and rig.core.policy_name == "manual"


def test_group_without_a_policy_runs_as_manual():
    rig = CoordinatorRig(group="Z")
    rig.start_trial()
    rig.adverse(3.0)
    assert rig.events == [] and rig.core.policy_name == "manual"


def test_affect_policy_assists_the_pending_subgoal_with_its_pair():
    rig = CoordinatorRig()
    rig.start_trial("test_tube_2", "right")
    rig.adverse()
    [req] = rig.requests
    assert (req.pair, req.object_name, req.policy) == ("right", "test_tube_2", "affect")


def linger(rig: CoordinatorRig, seconds: float, tcp=NEAR, pair: str = "left", period_s: float = 0.1) -> None:
    """The slave TCP held at `tcp`, with fresh targets, for `seconds`."""
    for _ in range(round(seconds / period_s)):
        rig.target("red_block", pair, OBJECT_XYZ)
        rig.slave(pair, [*tcp, 0.0, 0.0, 0.0])
        rig.run(period_s)


def geometry_rig(**kw) -> CoordinatorRig:
    rig = CoordinatorRig(group="B", tcp=tcp_is_q, **kw)
    rig.start_trial("red_block", "left")
    return rig


def test_geometry_fires_when_the_tcp_lingers_near_the_subgoal_for_the_dwell_time():
    rig = geometry_rig()
    linger(rig, 2.9)
    assert rig.events == []
    linger(rig, 0.3)
    assert rig.states() == ["triggered", "requested", "accepted", "running"]
    ev = rig.events[0]
    assert ev.policy == "geometry" and ev.p_adverse is None
    assert "lingered 3.0 s within 0.06 m of 'red_block'" in ev.reason
    [req] = rig.requests
    assert (req.pair, req.object_name, req.approach_offset) == ("left", "red_block", [0.0, 0.0, 0.02])


def test_geometry_dwell_restarts_on_task_progress():
    rig = geometry_rig()
    linger(rig, 2.0)
    rig.task("progress", progress=0.3)
    linger(rig, 2.9)
    assert rig.events == []
    linger(rig, 0.3)
    assert rig.states()[0] == "triggered"


def test_geometry_dwell_restarts_when_the_tcp_leaves_the_radius():
    rig = geometry_rig()
    linger(rig, 2.5)
    linger(rig, 0.1, tcp=FAR)
    linger(rig, 2.8)
    assert rig.events == []


def test_geometry_ignores_the_other_pair_and_stale_targets():
    rig = geometry_rig()
    linger(rig, 4.0, pair="right")  # the sub-goal is the left pair's
    rig.target("red_block", "left", OBJECT_XYZ)
    for _ in range(40):  # near, but the only target is older than target_max_age_s = 1 s after a second
        rig.slave("left", [*NEAR, 0.0, 0.0, 0.0])
        rig.run(0.1)
    assert rig.events == []


def test_geometry_fires_on_repeated_failed_grasps_of_the_subgoal():
    rig = geometry_rig()
    rig.task("error", pair="left", detail="misgrasp")
    rig.task("error", pair="left", detail="gripper timeout")  # not a failed grasp
    assert rig.events == []
    rig.task("error", pair="left", detail="drop")
    assert rig.states()[:2] == ["triggered", "requested"]
    assert rig.events[0].reason == "2 failed grasps of 'red_block' (limit 2)"


def test_geometry_counts_the_simulators_failed_grasps_by_the_kind_leading_their_detail():
    from sim.tasks.records import TaskRecord

    rig = geometry_rig()
    for error in ("misgrasp", "collision", "drop"):
        ev = TaskRecord(1.0, "error", 0.0, pair="left", error=error, detail="left gripper closed 30 mm from it")
        detail = ev.as_task_event(t_ns=1, participant="P01", group="B", task=1, trial=1).detail
        assert detail.startswith(f"{error}: ")
        rig.task("error", pair="left", detail=detail)
    assert rig.states()[:2] == ["triggered", "requested"]
    assert rig.events[0].reason == "2 failed grasps of 'red_block' (limit 2)"


def test_failed_grasps_of_a_previous_subgoal_do_not_count():
    rig = geometry_rig()
    rig.task("error", pair="left", detail="drop")
    rig.subgoal("green_block", "left")
    rig.task("error", pair="left", detail="drop")
    assert rig.events == []


def test_geometry_rule_with_forward_kinematics_of_the_slave():
    from services.arm_controller.kinematics import ArmKinematics

    q = [0.1, 0.6, -0.8, 0.0, 0.5, 0.0]
    below_tcp = ArmKinematics.default().fk(np.asarray(q))[:3, 3] - np.array([0.0, 0.0, 0.03])
    rig = CoordinatorRig(group="B")  # no injected TCP source: ArmKinematics.default().fk
    rig.start_trial("red_block", "left")
    for _ in range(32):
        rig.target("red_block", "left", below_tcp.tolist())
        rig.slave("left", q)
        rig.run(0.1)
    assert rig.states()[:2] == ["triggered", "requested"]


@pytest.mark.parametrize("group", ["B", "C"])
def test_every_assisting_policy_uses_the_same_pipeline(group):
    rig = geometry_rig() if group == "B" else CoordinatorRig(group="C")
    if group == "B":
        linger(rig, 3.2)
    else:
        rig.start_trial()
        rig.adverse()
    assert rig.states() == ["triggered", "requested", "accepted", "running"]
    assert len(rig.perception.queries) == len(rig.arm.requests) == 1


def test_arm_states_without_a_usable_tcp_are_no_evidence_and_no_error():
    rig = CoordinatorRig(group="B")  # real kinematics: five joint angles have no forward kinematics
    rig.start_trial("red_block", "left")
    for _ in range(40):
        rig.target("red_block", "left", OBJECT_XYZ)
        rig.slave("left", [0.0] * 5)
        rig.run(0.1)
    assert rig.events == [] and rig.service.ctx.handler_errors == 0
    assert rig.core.policy.unusable_states == 40


def test_lingering_while_the_pair_is_assisted_is_not_evidence():
    rig = CoordinatorRig(config("geometry.cooldown_s=0.0"), group="B", tcp=tcp_is_q)
    rig.start_trial("red_block", "left")
    rig.arm.script = [("accepted", "", 0.0), ("running", "", 0.1), ("completed", "", 5.0)]
    linger(rig, 3.2)
    first = rig.events[0].episode_id
    linger(rig, 5.0)  # the assisted slave hovers by the object: the arm controller moves it, not the operator
    assert rig.episode_ids() == [first] and rig.states(first)[-1] == "completed"
    linger(rig, 2.8)  # the dwell starts afresh when the operator has the pair back
    assert rig.episode_ids() == [first]
    linger(rig, 0.4)
    assert len(rig.episode_ids()) == 2


def _subscribed(rig: CoordinatorRig, key: str) -> bool:
    """Whether anyone subscribes to `key`: of the rig's sessions only the coordinator reads arms and targets."""
    return any(s.key_expr == key for s in rig.net.subscriptions)


def test_arm_states_and_targets_are_subscribed_only_while_a_policy_that_reads_them_runs():
    left, right = keys.arm_state(SITE, "left", "slave"), keys.arm_state(SITE, "right", "slave")
    targets = keys.object_target(SITE, "*", "*")
    rig = CoordinatorRig(group="C")
    rig.start_trial("red_block", "left")
    coordinator = rig.service.service
    assert coordinator.streams == frozenset()
    assert not any(_subscribed(rig, k) for k in (left, right, targets))
    rig.task("end")
    rig.group, rig.trial = "B", 2
    rig.start_trial("red_block", "left")
    assert coordinator.streams == {left, targets}  # the slave of the pending sub-goal's pair only
    assert _subscribed(rig, left) and _subscribed(rig, targets) and not _subscribed(rig, right)
    rig.subgoal("blue_block", "right")
    assert coordinator.streams == {right, targets}
    assert _subscribed(rig, right) and not _subscribed(rig, left)
    rig.task("end")
    assert coordinator.streams == frozenset()
    assert not any(_subscribed(rig, k) for k in (left, right, targets))


def test_the_geometry_policy_reads_each_slave_at_its_configured_rate_and_still_fires():
    rig = CoordinatorRig(config("geometry.arm_rate_hz=10.0"), group="B", tcp=tcp_is_q)
    rig.start_trial("red_block", "left")
    linger(rig, 1.0, period_s=0.01)  # 100 Hz states of the left slave
    key = keys.arm_state(SITE, "left", "slave")
    stats = rig.service.ctx.bus.stats.snapshot()
    assert (stats["rx"][key], stats["thinned"][key]) == (100, 90)
    linger(rig, 2.1, period_s=0.01)
    assert rig.states() == ["triggered", "requested", "accepted", "running"]
