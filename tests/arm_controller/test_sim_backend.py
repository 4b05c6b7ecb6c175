"""The sim arm backend: an ArmDriver whose cable is the bus, against simulated servo arms."""

import numpy as np
import pytest

from common import keys
from common.bus import InProcNetwork
from common.messages import JointCommand
from common.runtime import BatchContext
from models.piper import FIRMWARE_LOWER as PIPER_LOWER
from models.piper import FIRMWARE_UPPER as PIPER_UPPER
from services.arm_controller.drivers import (
    ArmConnectionError,
    ArmFault,
    ArmMode,
    ArmNotConnectedError,
    ArmRole,
    ArmStateError,
    JointLimitError,
    arm_backend,
    arm_config_from_mapping,
    make_arm_driver,
)
from services.arm_controller.drivers.sim import ServoArm, SimArm, SimArmConfig, SimArmPeer

SITE = "sim"
Q0 = np.array([0.0, 1.72, -1.04, 0.0, 0.98, 0.0])


class Link:
    """A simulated arm on one side of the in-process bus, a driver bound to a service context on the other."""

    def __init__(self, role: str = "slave", **fields: object) -> None:
        self.net = InProcNetwork(SITE)
        self.arm = ServoArm(q=Q0.copy(), hand=role == "master")
        SimArmPeer(BatchContext(self.net.session(), "sim_arms"), {("left", role): self.arm})
        self.ctx = BatchContext(self.net.session(), "arm_controller")
        self.targets: list[JointCommand] = []
        self.net.session().subscribe(
            keys.sim_arm_target(SITE, "left", role), JointCommand, lambda k, m: self.targets.append(m)
        )
        config = arm_config_from_mapping({"type": "sim", "role": role, **fields})
        self.driver = make_arm_driver(config).bind(self.ctx, "left")
        self.driver.connect()

    def run(self, s: float) -> None:
        self.net.run_for(s)


def test_sim_backend_is_registered_under_its_type_name():
    backend = arm_backend("sim")
    assert backend.config_type is SimArmConfig
    assert backend.factory is SimArm


def test_an_unbound_sim_driver_refuses_to_connect_and_says_how_to_bind_it():
    driver = make_arm_driver(SimArmConfig(role=ArmRole.SLAVE))
    with pytest.raises(ArmNotConnectedError, match=r"bind\(ctx, pair\)"):
        driver.connect()


def test_the_driver_reads_the_simulated_arm_and_its_targets_move_the_arm():
    link = Link()
    with pytest.raises(ArmConnectionError, match="no joint state"):
        link.driver.read_state()
    link.run(0.02)
    state = link.driver.read_state()
    np.testing.assert_allclose(state.joint_positions, link.arm.q)
    assert state.stamp_ns == link.net.clock.now_ns()  # stamped on arrival, by the service clock
    link.driver.enable()
    link.driver.set_mode(ArmMode.POSITION)
    target = Q0 + np.array([0.1, -0.1, 0.05, 0.0, 0.0, 0.2])
    link.driver.command_joints(target)
    link.run(0.0)
    assert link.targets[-1].q == pytest.approx(target.tolist())
    link.run(0.5)
    np.testing.assert_allclose(link.driver.read_state().joint_positions, target, atol=1e-4)
    assert link.driver.read_state().mode is ArmMode.POSITION


def test_the_gripper_command_reaches_the_simulated_gripper():
    link = Link()
    link.run(0.02)
    link.driver.enable()
    link.driver.set_mode(ArmMode.POSITION)
    link.driver.command_gripper(0.04, 0.5)
    link.run(0.3)
    assert link.driver.read_state().gripper_opening_m == pytest.approx(0.04, abs=1e-4)


def test_a_command_outside_the_limits_is_refused_and_never_reaches_the_arm():
    link = Link()
    link.run(0.02)
    link.driver.enable()
    link.driver.set_mode(ArmMode.POSITION)
    with pytest.raises(JointLimitError, match="j2"):
        link.driver.command_joints(np.array([0.0, 3.5, -1.0, 0.0, 0.0, 0.0]))
    assert link.targets == []


def test_the_sim_master_is_driven_only_in_motion_output():
    link = Link("master")
    link.run(0.02)
    assert link.driver.capabilities.can_drive_master
    assert ArmMode.MOTION_OUTPUT in link.driver.capabilities.modes
    link.driver.enable()
    link.driver.set_mode(ArmMode.TEACH)
    with pytest.raises(ArmStateError, match="teach"):
        link.driver.command_joints(Q0)
    link.driver.set_mode(ArmMode.MOTION_OUTPUT)
    target = Q0 + 0.1
    link.driver.command_joints(target)
    link.run(0.02)
    link.driver.command_joints(target)
    link.run(0.02)
    assert np.abs(link.arm.q - target).max() < 0.05  # moving to the target while driven


def test_a_master_configured_as_not_drivable_refuses_motion_output():
    link = Link("master", can_drive_master=False)
    assert not link.driver.capabilities.can_drive_master
    link.driver.enable()
    with pytest.raises(ArmStateError, match="cannot be driven"):
        link.driver.set_mode(ArmMode.MOTION_OUTPUT)


def test_an_emergency_stop_freezes_the_arm_and_refuses_commands_until_resume():
    link = Link()
    link.run(0.02)
    link.driver.enable()
    link.driver.set_mode(ArmMode.POSITION)
    link.driver.command_joints(Q0 + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    link.run(0.05)
    link.driver.emergency_stop()
    link.run(0.0)
    frozen = np.array(link.targets[-1].q)
    assert abs(frozen[0] - Q0[0]) > 0.05  # it was moving: the stop holds it where it is, not at the target
    np.testing.assert_allclose(frozen, link.driver.read_state().joint_positions)
    link.run(0.5)
    assert np.abs(link.arm.q - frozen).max() < 1e-6
    assert ArmFault.EMERGENCY_STOP in link.driver.read_state().faults
    with pytest.raises(ArmStateError, match="emergency-stopped"):
        link.driver.command_joints(Q0)
    link.driver.resume()
    assert link.driver.commanded_mode is ArmMode.IDLE
    link.driver.enable()
    link.driver.set_mode(ArmMode.POSITION)
    link.driver.command_joints(Q0)
    link.run(0.5)
    np.testing.assert_allclose(link.arm.q, Q0, atol=1e-4)


def test_feedback_older_than_the_stale_limit_is_flagged():
    link = Link(stale_after_s=0.05)
    link.run(0.02)
    assert ArmFault.FEEDBACK_STALE not in link.driver.read_state().faults
    link.arm.paused = True
    link.run(0.1)
    state = link.driver.read_state()
    assert ArmFault.FEEDBACK_STALE in state.faults
    assert link.net.clock.now_ns() - state.stamp_ns >= 0.09e9


def test_a_frame_read_again_reports_stops_modes_and_staleness_that_came_after_it():
    link = Link(stale_after_s=0.05)
    link.run(0.02)
    link.arm.paused = True  # no new frame from here on: every read below is of the same frame
    link.driver.enable()
    link.driver.set_mode(ArmMode.POSITION)
    first = link.driver.read_state()
    assert first.mode is ArmMode.POSITION and first.enabled and not first.faults
    link.driver.emergency_stop()
    assert ArmFault.EMERGENCY_STOP in link.driver.read_state().faults
    link.driver.resume()
    resumed = link.driver.read_state()
    assert resumed.mode is ArmMode.IDLE and not resumed.enabled and ArmFault.EMERGENCY_STOP not in resumed.faults
    link.run(0.1)
    assert ArmFault.FEEDBACK_STALE in link.driver.read_state().faults
    assert link.driver.read_state().stamp_ns == first.stamp_ns


def test_binding_after_connect_is_refused():
    link = Link()
    with pytest.raises(ArmConnectionError, match="before connect"):
        link.driver.bind(link.ctx, "right")


def test_the_driver_drives_the_simulators_slave_arm():
    """Against sim/world's SlaveArm (the simulator's own servo), wired to the sim keys as the simulator does."""
    arms = pytest.importorskip("sim.world.arms")
    config = pytest.importorskip("sim.world.config")
    servo = config.ServoConfig(
        v_max=(2.0,) * 6, a_max=(10.0,) * 6, gain_per_s=40.0, tracking_bound_rad=0.2,
        gripper_speed_m_s=0.1, max_substep_s=0.001,
    )  # fmt: skip
    limits = (np.array(PIPER_LOWER), np.array(PIPER_UPPER))
    slave = arms.SlaveArm("left", servo, limits, Q0.copy(), 0.0)
    net = InProcNetwork(SITE)
    sim = BatchContext(net.session(), "sim")

    last_q = [Q0.copy()]

    def on_target(_key: str, cmd: JointCommand) -> None:
        if cmd.q:  # a joint frame; a gripper frame (empty q) keeps the joint target
            last_q[0] = np.array(cmd.q)
        slave.command(last_q[0], cmd.gripper_m)

    def publish(now_ns: int) -> None:
        slave.step(0.005)
        sim.publish(keys.sim_arm_joints(SITE, "left", "slave"), slave.arm_state(now_ns, "left", "slave"))

    sim.subscribe(keys.sim_arm_target(SITE, "left", "slave"), JointCommand, on_target)
    sim.every(0.005, publish)
    driver = make_arm_driver(SimArmConfig(role=ArmRole.SLAVE)).bind(BatchContext(net.session(), "ac"), "left")
    driver.connect()
    driver.enable()
    driver.set_mode(ArmMode.POSITION)
    net.run_for(0.02)
    target = Q0 + np.array([0.2, -0.1, 0.1, 0.0, 0.0, 0.3])
    driver.command_joints(target)
    driver.command_gripper(0.03, 0.5)
    net.run_for(1.0)
    state = driver.read_state()
    np.testing.assert_allclose(state.joint_positions, target, atol=1e-3)
    assert state.gripper_opening_m == pytest.approx(0.03, abs=1e-3)
    assert state.enabled and state.faults == frozenset()
