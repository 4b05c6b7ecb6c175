"""Manual relay: calibration, gripper mapping, per-step clamp, watchdog hold and the start-up alignment guard."""

import numpy as np
import pytest

from services.arm_controller.relay import ManualRelay, PairCalibration
from tests.arm_controller.rig import DT, Q_HOME, ArmRig, max_step, q_of

STEP = 0.015  # relay.max_step_rad in deploy/config/arm_controller.toml


def test_calibration_maps_master_to_slave_and_back():
    cal = PairCalibration(signs=np.array([1, -1, 1, -1, 1, 1.0]), offsets=np.array([0.1, 0, -0.2, 0, 0, 0.05]))
    q_master = np.array([0.3, 1.0, -0.5, 0.2, 0.4, -0.1])
    q_slave = cal.to_slave(q_master)
    np.testing.assert_allclose(q_slave, [0.4, -1.0, -0.7, -0.2, 0.4, -0.05])
    np.testing.assert_allclose(cal.to_master(q_slave), q_master)


def test_gripper_mapping_scales_and_clamps_to_the_slave_range():
    cal = PairCalibration(np.ones(6), np.zeros(6), gripper_scale=2.0, gripper_offset_m=-0.01, gripper_max_m=0.08)
    assert cal.gripper(0.02) == pytest.approx(0.03)
    assert cal.gripper(0.0) == 0.0
    assert cal.gripper(0.07) == 0.08


def test_a_handle_without_a_reading_commands_no_gripper_so_the_slave_gripper_holds():
    cal = PairCalibration.identity()
    assert cal.gripper(float("nan")) is None and cal.gripper(float("inf")) is None
    relay = ManualRelay(cal, align_threshold_rad=0.15, ramp_s=0.5)
    assert relay.target(np.zeros(6), float("nan"))[1] is None
    relay.start_ramp(np.zeros(6), 0.05, 0)
    assert relay.ramp_target(np.zeros(6), float("nan"), 250_000_000)[1] == 0.05  # held, not closed


def test_the_ramp_blends_from_the_hold_pose_and_ends_exactly_on_the_master():
    relay = ManualRelay(PairCalibration.identity(), align_threshold_rad=0.15, ramp_s=0.5)
    hold, master = np.zeros(6), np.full(6, 0.1)
    relay.start_ramp(hold, 0.0, 0)
    q, g, done = relay.ramp_target(master, 0.04, 250_000_000)
    np.testing.assert_allclose(q, 0.05)
    assert g == pytest.approx(0.02) and not done
    q, g, done = relay.ramp_target(master, 0.04, 500_000_000)
    np.testing.assert_allclose(q, master)
    assert done and not relay.ramping


def test_both_pairs_relay_their_masters_every_cycle():
    rig = ArmRig()
    rig.start_manual()
    rig.arms[("left", "master")].hand_dq = np.array([0.3, 0.1, 0.0, 0.0, 0.0, 0.0])
    rig.arms[("right", "master")].hand_dq = np.array([-0.2, 0.0, -0.1, 0.0, 0.0, 0.2])
    t0 = rig.now_ns
    rig.run(1.0)
    for pair in ("left", "right"):
        relayed = rig.sent(pair, "slave", "relay", after_ns=t0)
        assert len(relayed) == pytest.approx(1.0 / DT, abs=1)
        master, slave = rig.arms[(pair, "master")], rig.arms[(pair, "slave")]
        np.testing.assert_allclose(relayed[-1].q, master.q, atol=0.3 * DT + 1e-9)  # the latest master frame
        assert np.abs(slave.q - master.q).max() < 0.02  # the slave tracks (servo lag only)
        assert rig.mode(pair).mode == "manual"


def test_relay_applies_each_pairs_calibration_and_gripper_mapping():
    offsets = np.array([0.1, 0.0, 0.0, 0.0, -0.05, 0.0])
    signs = np.array([1, 1, 1, 1, 1, -1.0])
    master_q0 = (Q_HOME - offsets) * signs  # so master and slave start aligned
    rig = ArmRig(
        [
            f"pairs.left.offsets_rad={offsets.tolist()}",
            "pairs.left.signs=[1, 1, 1, 1, 1, -1]",
            "pairs.left.gripper={scale = 0.5, offset_m = 0.01}",
        ],
        q0={("left", "master"): master_q0},
    )
    rig.start_manual()
    master = rig.arms[("left", "master")]
    master.hand_dq = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    master.hand_gripper_m_s = 0.05
    rig.run(0.5)
    last = rig.sent("left", "slave", "relay")[-1]
    np.testing.assert_allclose(last.q, signs * master.q + offsets, atol=0.3 * DT + 1e-9)
    assert last.gripper_m == pytest.approx(0.5 * master.gripper_m + 0.01, abs=0.05 * DT + 1e-9)


def test_a_fast_master_is_followed_no_faster_than_the_step_clamp():
    rig = ArmRig()
    rig.start_manual()
    rig.arms[("left", "master")].hand_dq = np.array([6.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 0.03 rad per cycle
    t0 = rig.now_ns
    rig.run(0.2)
    relayed = rig.sent("left", "slave", "relay", after_ns=t0)
    steps = np.abs(np.diff(q_of(relayed), axis=0))
    assert steps.max() <= STEP + 1e-12
    assert steps[:, 0].min() == pytest.approx(STEP)  # every cycle clamped on j1
    assert rig.node.health_extra()["clamped_left"] > 0


def test_lost_master_frames_make_the_slave_hold_its_last_command():
    rig = ArmRig()
    rig.start_manual()
    master = rig.arms[("left", "master")]
    master.hand_dq = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig.run(0.2)
    master.paused = True
    t_lost = rig.now_ns
    hold = rig.run_until_mode("left", "holding", timeout_s=0.5)
    assert "no master frame for" in hold.reason and "limit 0.100 s" in hold.reason
    assert 0.1e9 < hold.t_ns - t_lost <= 0.1e9 + 2 * DT * 1e9
    last = rig.sent("left", "slave")[-1]
    slave_q = rig.arms[("left", "slave")].q.copy()
    rig.run(0.5)
    assert rig.sent("left", "slave")[-1] == last  # nothing sent while holding
    np.testing.assert_allclose(rig.arms[("left", "slave")].q, last.q, atol=1e-3)
    assert np.abs(rig.arms[("left", "slave")].q - slave_q).max() < 1e-3
    cycles = (rig.now_ns - t_lost) / 1e9 / DT
    assert len(rig.sent("right", "slave", "relay", after_ns=t_lost)) == pytest.approx(cycles, abs=1)  # relays on
    master.hand_dq = np.zeros(6)
    master.paused = False
    rig.run_until_mode("left", "manual", timeout_s=1.5)
    assert max_step(rig.sent("left", "slave", after_ns=t_lost - round(0.1e9))) <= STEP + 1e-12


def test_the_relay_does_not_engage_while_the_master_is_far_from_the_slave():
    far = Q_HOME + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig = ArmRig(q0={("left", "master"): far})
    rig.run(1.0)
    mode = rig.mode("left")
    assert mode.mode == "aligning" and "gap 0.500 rad on j1" in mode.reason
    assert rig.sent("left", "slave") == []
    np.testing.assert_allclose(rig.arms[("left", "slave")].q, Q_HOME)
    assert rig.mode("right").mode == "manual"  # the other pair is not held back
    master = rig.arms[("left", "master")]
    master.hand_dq = np.array([-0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # the operator brings the master over
    rig.run(0.75)
    master.hand_dq = np.zeros(6)
    ramp = rig.run_until_mode("left", "manual", timeout_s=1.0)
    sent = rig.sent("left", "slave")
    assert sent[0].source == "align"
    np.testing.assert_allclose(sent[0].q, Q_HOME, atol=1e-9)  # the ramp starts where the slave holds
    assert max_step(sent) <= STEP + 1e-12
    assert ramp.t_ns - sent[0].t_ns == pytest.approx(0.5e9, abs=DT * 1e9)
