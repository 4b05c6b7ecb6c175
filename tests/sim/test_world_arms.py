"""Slave and master arms: servo limits and convergence, faults, master modes, world frames."""

import msgspec
import numpy as np
import pytest

from common.config import ConfigError
from sim.world import MasterModeError, World, load_world_config
from sim.world.config import ServoConfig

CONFIG = load_world_config()
READY = np.array([0.0, 1.72, -1.04, 0.0, 0.98, 0.0])  # tool down, TCP 0.30 m in front of the base


@pytest.fixture(scope="module")
def world_template():
    return World(CONFIG)


def fresh_world(template: World) -> World:
    return World(CONFIG, template.kinematics, table_rgb=template.table.rgb)


@pytest.mark.parametrize("dt", [0.001, 0.005, 0.02])
def test_slave_servo_respects_velocity_and_acceleration_limits(world_template, dt):
    world = fresh_world(world_template)
    arm = world.slaves["left"]
    v_max, a_max = np.array(CONFIG.slave.v_max), np.array(CONFIG.slave.a_max)
    arm.command(READY)
    dq_before = arm.dq
    for _ in range(round(2.0 / dt)):
        world.step(dt)
        dq = arm.dq
        assert np.all(np.abs(dq) <= v_max + 1e-9)
        # over one world step of n substeps the speed changes by at most a_max·dt
        assert np.all(np.abs(dq - dq_before) <= a_max * dt + 1e-9)
        dq_before = dq
    assert np.abs(arm.dq).max() > 0 or np.allclose(arm.q, READY)


def test_slave_servo_converges_without_overshoot(world_template):
    world = fresh_world(world_template)
    arm = world.slaves["right"]
    start = arm.q
    arm.command(READY)
    overshoot = 0.0
    for _ in range(300):
        world.step(0.01)
        beyond = (arm.q - READY) * np.sign(READY - start)
        overshoot = max(overshoot, float(beyond.max()))
    assert np.array_equal(arm.q, READY)  # settles exactly
    assert not arm.dq.any()
    assert overshoot < 1e-3


def test_slave_reaches_its_top_speed_on_a_long_move(world_template):
    world = fresh_world(world_template)
    arm = world.slaves["left"]
    target = np.array([2.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    arm.command(target)
    peak = 0.0
    for _ in range(200):
        world.step(0.005)
        peak = max(peak, abs(arm.dq[0]))
    assert peak == pytest.approx(CONFIG.slave.v_max[0], rel=1e-6)


def test_motion_is_the_same_for_step_sizes_that_are_multiples_of_the_substep(world_template):
    paths = []
    for dt, n in ((0.005, 200), (0.02, 50)):
        world = fresh_world(world_template)
        world.slaves["left"].command(READY, 0.05)
        for _ in range(n):
            world.step(dt)
        paths.append((world.slaves["left"].q, world.slaves["left"].gripper_m))
    np.testing.assert_allclose(paths[0][0], paths[1][0], atol=1e-12)
    assert paths[0][1] == pytest.approx(paths[1][1])


def test_large_target_jump_raises_a_tracking_error_until_caught_up(world_template):
    world = fresh_world(world_template)
    arm = world.slaves["left"]
    arm.command(READY)
    world.step(0.01)
    assert any(e.startswith("tracking: j2") for e in arm.errors)
    for _ in range(300):
        world.step(0.01)
    assert arm.errors == []


def test_target_outside_joint_limits_is_clamped_and_reported(world_template):
    world = fresh_world(world_template)
    arm = world.slaves["left"]
    q = READY.copy()
    q[2] = 0.5  # j3 stops at 0
    arm.command(q)
    assert any("target clamped: j3" in e for e in arm.errors)
    for _ in range(300):
        world.step(0.01)
    assert arm.q[2] == pytest.approx(0.0)
    assert arm.q[2] <= world.kinematics.upper[2]


def test_gripper_is_rate_limited_and_stops_at_an_object(world_template):
    world = fresh_world(world_template)
    arm = world.slaves["left"]
    speed = CONFIG.slave.gripper_speed_m_s
    arm.command(arm.q, 0.08)
    world.step(0.1)
    assert arm.gripper_m == pytest.approx(min(0.08, CONFIG.home_gripper_m + speed * 0.1))
    for _ in range(20):
        world.step(0.1)
    assert arm.gripper_m == pytest.approx(0.08)
    arm.set_gripper_stop(0.04)
    arm.command(arm.q, 0.0)
    for _ in range(20):
        world.step(0.1)
    assert arm.gripper_m == pytest.approx(0.04)
    arm.set_gripper_stop(None)
    world.step(0.1)
    assert arm.gripper_m == pytest.approx(0.04 - speed * 0.1)


def test_disabled_slave_ignores_commands_and_says_so(world_template):
    world = fresh_world(world_template)
    arm = world.slaves["right"]
    arm.disable()
    arm.command(READY)
    world.step(0.5)
    assert np.array_equal(arm.q, np.asarray(CONFIG.home_q))
    reading = arm.reading()
    assert not reading.enabled and reading.mode == "disabled"
    assert any("disabled: 1 commands ignored" in e for e in reading.errors)
    arm.enable()
    arm.command(READY)
    world.step(0.5)
    assert not np.array_equal(arm.q, np.asarray(CONFIG.home_q))


def test_master_refuses_position_commands_in_teaching_mode(world_template):
    master = fresh_world(world_template).masters["left"]
    assert master.mode == "teach" and not master.can_be_driven
    with pytest.raises(MasterModeError, match="request_mode\\('motion'\\)"):
        master.command(READY)


def test_master_follows_the_hand_in_teaching_mode(world_template):
    world = fresh_world(world_template)
    master = world.masters["right"]
    hand = np.array([0.1, 0.2, -0.3, 0.0, 0.1, 0.0])
    assert master.hand_input(hand, 0.03)
    world.step(0.01)
    np.testing.assert_allclose(master.q, hand)
    np.testing.assert_allclose(master.dq, (hand - np.asarray(CONFIG.home_q)) / 0.01)
    assert master.gripper_m == pytest.approx(0.03)
    world.step(0.01)  # no new hand input: the hand holds the arm still
    assert not master.dq.any()


def test_master_is_driven_only_in_motion_output_mode_after_the_switch(world_template):
    world = fresh_world(world_template)
    master = world.masters["left"]
    master.request_mode("motion")
    assert not master.can_be_driven  # the switch takes mode_switch_s
    world.step(CONFIG.master.mode_switch_s / 2)
    assert not master.can_be_driven and master.mode == "teach"
    world.step(CONFIG.master.mode_switch_s / 2 + 1e-6)
    assert master.can_be_driven and master.mode == "motion"
    assert not master.hand_input(np.zeros(6), 0.0)  # the arm moves the hand now
    master.command(READY, 0.02)
    v_max = np.array(CONFIG.master.v_max)
    for _ in range(300):
        world.step(0.01)
        assert np.all(np.abs(master.dq) <= v_max + 1e-9)
    np.testing.assert_allclose(master.q, READY)
    master.request_mode("teach")
    with pytest.raises(MasterModeError):
        master.command(np.zeros(6))


def test_reading_becomes_an_arm_state_message(world_template):
    arm = fresh_world(world_template).slaves["left"]
    msg = arm.arm_state(123, "left", "slave")
    assert msg.t_ns == 123 and msg.pair == "left" and msg.role == "slave"
    assert msg.q == list(CONFIG.home_q) and msg.mode == "position" and msg.enabled


def test_an_arm_state_is_the_arms_reading(world_template):
    world = fresh_world(world_template)
    slave, master = world.slaves["left"], world.masters["right"]
    slave.command(np.full(6, 9.0), 0.03)  # outside the limits: clamped, and far from the target (tracking error)
    master.request_mode("motion")
    for _ in range(20):
        world.step(0.01)
    master.command(READY)
    world.step(0.01)
    for arm, pair, role in ((slave, "left", "slave"), (master, "right", "master")):
        r, msg = arm.reading(), arm.arm_state(7, pair, role)
        assert (msg.t_ns, msg.pair, msg.role) == (7, pair, role)
        assert (msg.q, msg.dq, msg.gripper_m) == (list(r.q), list(r.dq), r.gripper_m)
        assert (msg.mode, msg.enabled, msg.errors) == (r.mode, r.enabled, list(r.errors))
    assert slave.arm_state(7, "left", "slave").errors  # the case with errors was covered


def test_tcp_in_the_base_frame_matches_forward_kinematics(world_template):
    world = fresh_world(world_template)
    for pair in ("left", "right"):
        world.slaves[pair].command(READY)
    for _ in range(300):
        world.step(0.01)
    for pair in ("left", "right"):
        expected = world.kinematics.fk(READY)[:3, 3]
        np.testing.assert_allclose(world.to_base(pair, world.tcp_position(pair)), expected, atol=1e-12)
        base = CONFIG.pairs[pair].base_xyz_m
        np.testing.assert_allclose(world.T_world_base(pair)[:3, 3], base)
        np.testing.assert_allclose(world.tcp_position(pair), np.add(base, expected), atol=1e-12)


def test_world_state_puts_arm_bases_with_fixed_bodies_and_links_with_moving(world_template):
    state = fresh_world(world_template).state()
    assert len(state.fixed) == 2 and len(state.moving) == 2 * 6
    assert all(b.rgb == (62, 63, 67) for b in state.fixed)


def test_world_step_refuses_non_positive_dt(world_template):
    with pytest.raises(ValueError, match="dt > 0"):
        fresh_world(world_template).step(0.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_joint_targets_and_hand_poses_are_refused_and_change_nothing(world_template, bad):
    world = fresh_world(world_template)
    slave, master = world.slaves["left"], world.masters["left"]
    q = READY.copy()
    q[3] = bad
    before = slave.q.copy(), master.q.copy()
    with pytest.raises(ValueError, match="6 finite angles"):
        slave.command(q)
    with pytest.raises(ValueError, match="6 finite joint angles"):
        master.hand_input(q, 0.02)
    with pytest.raises(ValueError, match="6 finite values"):
        world.kinematics.fk(q)
    world.step(0.01)
    for kept, now in zip(before, (slave.q, master.q), strict=True):
        np.testing.assert_array_equal(kept, now)
    assert slave.version == 0  # the target stayed where the arm rests: the step moved nothing


def test_world_config_refuses_an_unstable_servo_and_unknown_pairs():
    with pytest.raises(ValueError, match="gain_per_s × max_substep_s"):
        msgspec.convert({**msgspec.to_builtins(CONFIG.slave), "max_substep_s": 0.05}, ServoConfig)
    with pytest.raises(ConfigError, match="pairs"):
        load_world_config(overrides=["pairs.middle.base_xyz_m=[0.0, 0.0, 0.0]", "pairs.middle.base_yaw_deg=0.0"])


def test_a_live_worlds_jittered_steps_keep_its_memory_flat(world_template):
    # live, every step's length differs (the timer's jitter); what the servos keep per step length must not grow
    import tracemalloc

    world = fresh_world(world_template)
    rng = np.random.default_rng(3)
    tracemalloc.start()
    try:
        for dt in rng.uniform(0.008, 0.012, 500):
            world.slaves["left"].command(READY + rng.normal(0.0, 0.05, 6))
            world.step(float(dt))
        before = tracemalloc.take_snapshot()
        for dt in rng.uniform(0.008, 0.012, 4000):
            world.slaves["left"].command(READY + rng.normal(0.0, 0.05, 6))
            world.step(float(dt))
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename") if s.size_diff > 0)
    assert grown < 64 * 1024, f"{grown} bytes more after 4,000 jittered steps"
