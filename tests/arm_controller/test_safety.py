"""Safety: stops brake within limits in one cycle, nothing moves while stopped, no command exceeds its limits."""

import numpy as np
import pytest

from common.messages import OperatorStop
from services.arm_controller.drivers import PIPER_LIMITS, ArmMode
from services.arm_controller.safety import CommandLimiter, SafetyMonitor
from tests.arm_controller.rig import DT, Q_HOME, ArmRig, max_step, q_of

STEP = 0.015
V_MAX, A_MAX, J_MAX = 1.0, 2.0, 10.0  # assist.limits in deploy/config/arm_controller.toml
LOWER, UPPER = np.array(PIPER_LIMITS.lower_rad), np.array(PIPER_LIMITS.upper_rad)


def _stop(t: int, source: str = "pedal", active: bool = True) -> OperatorStop:
    return OperatorStop(t_ns=t, source=source, active=active)


def test_the_limiter_clamps_each_step_and_clips_to_the_joint_range():
    lim = CommandLimiter(LOWER, UPPER, 0.01, margin_rad=1e-4, period_s=DT)
    with pytest.raises(RuntimeError, match="before reseed"):
        lim.limit(Q_HOME, None, 0)
    lim.reseed(Q_HOME, 0.0, 0)
    q, g = lim.limit(Q_HOME + np.array([0.5, -0.003, 0, 0, 0, 0]), 0.05, 5_000_000)
    np.testing.assert_allclose(q - Q_HOME, [0.01, -0.003, 0, 0, 0, 0])
    assert g == pytest.approx(0.002)  # the gripper is rate-limited too
    np.testing.assert_allclose(lim.velocity(), [2.0, -0.6, 0, 0, 0, 0])
    lim.reseed(np.array([0.0, 3.139, -1.0, 0.0, 0.0, 0.0]), None, 0)
    q, _ = lim.limit(np.array([0.0, 3.5, -1.0, 0.0, 0.0, 0.0]), None, 5_000_000)
    assert q[1] == pytest.approx(3.14 - 1e-4)
    assert (lim.clamped, lim.clipped) == (1, 1)


def test_a_stop_holds_until_every_source_that_set_it_releases_it():
    monitor = SafetyMonitor(["estop"])
    assert monitor.on_stop(_stop(1, "pedal")).kind == "engaged"
    assert monitor.on_stop(_stop(2, "console")) is None
    assert monitor.on_stop(_stop(3, "pedal", active=False)) is None and monitor.active
    escalated = monitor.on_stop(_stop(4, "estop"))
    assert escalated.kind == "escalated" and escalated.estop
    assert monitor.on_stop(_stop(5, "estop", active=False)) is None
    released = monitor.on_stop(_stop(6, "console", active=False))
    assert released.kind == "released" and released.estop  # an e-stop happened: the backends must resume
    assert not monitor.active


def test_an_operator_stop_mid_trajectory_brakes_within_one_cycle_and_within_limits():
    rig = ArmRig()
    rig.start_manual()
    rig.arms[("right", "master")].hand_dq = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig.request("left", "e1", p_object=[0.20, 0.15, 0.0])
    rig.run_until_event("e1", "running")
    rig.run(0.3)  # mid-trajectory, moving
    t_stop = rig.stop(source="pedal", reason="operator pressed the pedal")
    rig.run(2.0)
    aborted = rig.run_until_event("e1", "aborted", timeout_s=DT)
    assert aborted.reason == "operator_stop: operator stop from 'pedal': operator pressed the pedal"
    assert rig.mode("left").mode == "stopped" and rig.mode("right").mode == "stopped"
    for role in ("slave", "master"):
        after = rig.sent("left", role, after_ns=t_stop)
        assert after[0].source == "stop" and after[0].t_ns - t_stop <= DT * 1e9  # within one control cycle
        assert {c.source for c in after} == {"stop"}
        before = rig.sent("left", role)[-len(after) - 3 :]
        q = q_of(before)
        v = np.diff(q, axis=0) / DT
        a = np.diff(v, axis=0) / DT
        assert np.abs(v[0]).max() > 0.1  # it was moving when the stop came
        assert np.abs(v).max() <= V_MAX + 1e-6
        assert np.abs(a).max() <= A_MAX + J_MAX * DT + 1e-6
        assert np.abs(v[-1]).max() < 1e-3  # at rest at the end of the ramp
    right = rig.sent("right", "slave", after_ns=t_stop)
    assert {c.source for c in right} == {"stop"}  # the relaying pair braked as well
    held = {k: arm.q.copy() for k, arm in rig.arms.items() if k[1] == "slave"}
    n_sent = len(rig.commands)
    rig.run(1.0)  # the right master keeps moving: nothing follows it
    assert len(rig.commands) == n_sent
    for k, q in held.items():
        np.testing.assert_allclose(rig.arms[k].q, q, atol=1e-9)


def test_releasing_the_stop_returns_both_pairs_to_manual_through_aligning():
    rig = ArmRig()
    rig.start_manual()
    rig.stop(source="pedal")
    rig.run(0.2)
    t_release = rig.stop(source="pedal", active=False)
    for pair in ("left", "right"):
        manual = rig.run_until_mode(pair, "manual", timeout_s=2.0)
        path = [m.mode for m in rig.modes if m.pair == pair and m.t_ns >= t_release]
        assert path[0] == "aligning" and path[-1] == "manual" and manual.t_ns > t_release


def test_a_safety_stop_e_stops_every_backend_and_resume_realigns():
    rig = ArmRig()
    rig.start_manual()
    rig.request("left", "e1")
    rig.run_until_event("e1", "running")
    t_stop = rig.stop(source="estop", reason="light curtain")
    rig.run(0.0)
    assert all(drv.is_estopped for drv in rig.node.drivers.values())
    assert rig.episode("e1")[-1].reason.startswith("safety_stop: safety stop (e-stop) from 'estop'")
    assert rig.mode("left").reason.startswith("safety_stop:")
    rig.run(0.5)
    assert rig.sent("left", "slave", after_ns=t_stop) == [] and rig.sent("right", "slave", after_ns=t_stop) == []
    frozen = rig.arms[("left", "slave")].q.copy()  # the backend stopped it where it was, mid-trajectory
    rig.stop(source="estop", active=False)
    rig.run(0.0)
    assert not any(drv.is_estopped for drv in rig.node.drivers.values())
    assert rig.node.drivers[("left", "master")].commanded_mode is ArmMode.TEACH
    rig.run_until_mode("left", "manual", timeout_s=2.0)
    rig.run_until_mode("right", "manual", timeout_s=2.0)
    after = rig.sent("left", "slave", after_ns=t_stop)
    assert max_step(after) <= STEP + 1e-12
    np.testing.assert_allclose(after[0].q, frozen, atol=1e-9)  # the clamp restarts from the measured pose
    assert rig.node.health_extra()["driver_errors"] == 0.0


def test_no_command_ever_exceeds_the_joint_limits_or_the_step_clamp():
    rig = ArmRig()
    rig.start_manual()
    left, right = rig.arms[("left", "master")], rig.arms[("right", "master")]
    left.hand_dq = np.array([0.0, 4.0, 0.0, 0.0, 2.0, 0.0])  # the operator pushes j2 and j5 past their limits
    right.hand_dq = np.array([-8.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # and swings the other arm fast
    rig.run(1.0)
    left.hand_dq = right.hand_dq = np.zeros(6)
    left.q, right.q = Q_HOME.copy(), Q_HOME.copy()  # back to the start pose at once
    rig.run(1.5)  # the slaves follow at the clamp's pace
    rig.request("right", "e1", p_object=[0.20, -0.15, 0.0])
    rig.run(0.4)
    rig.stop()
    rig.run(1.0)
    rig.stop(active=False)
    rig.run(1.0)
    rig.request("left", "e2")
    rig.run(2.0)
    assert {c.source for c in rig.commands} == {"relay", "align", "assist", "stop"}, [
        (e.state, e.reason) for e in rig.events
    ]
    for pair in ("left", "right"):
        slave = rig.sent(pair, "slave")
        q = q_of(slave)
        assert np.all(q >= LOWER) and np.all(q <= UPPER)
        assert max_step(slave) <= STEP + 1e-12
        for episode in {c.episode_id for c in rig.sent(pair, "master")}:
            master = [c for c in rig.sent(pair, "master") if c.episode_id == episode or c.source == "stop"]
            assert max_step(master) <= STEP + 1e-12
            assert np.all(q_of(master) >= LOWER) and np.all(q_of(master) <= UPPER)
    assert q_of(rig.sent("left", "slave"))[:, 1].max() == pytest.approx(UPPER[1] - 1e-4)  # clipped at the limit
