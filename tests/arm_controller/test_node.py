"""The arm controller node: its config file, what it publishes, its health figures, driver faults, its entry point."""

import subprocess
import sys

import numpy as np
import pytest

from common import keys
from common.config import ConfigError, load_config
from common.messages import Health, JointCommand
from services.arm_controller.config import ArmControllerConfig
from services.arm_controller.drivers import ArmMode, ArmRole
from services.arm_controller.drivers.sim import SimArmConfig
from tests.arm_controller.rig import CONFIG, DT, REPO, SITE, ArmRig


def test_the_config_file_puts_both_pairs_on_the_sim_backend():
    cfg = load_config(CONFIG, ArmControllerConfig)
    assert sorted(cfg.pairs) == ["left", "right"]
    for pair in cfg.pairs.values():
        for role in ArmRole:
            assert isinstance(pair.driver_config(role), SimArmConfig)
    assert cfg.control.rate_hz == 200.0 and cfg.relay.watchdog_s == 0.1


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("pairs.left.signs=[1, 1, 1, 1, 1, 0]", "signs must be 6 values, each 1 or -1"),
        ('pairs.right.slave={type = "kuka"}', "unknown arm backend 'kuka'"),
        ('pairs.right.slave={type = "sim", role = "master"}', "implied by the section name"),
        ("relay.watchdog_s=-0.1", "relay.watchdog_s"),
        ("pairs.left.enabled=false", None),
    ],
)
def test_bad_config_is_refused_naming_the_field(override, message):
    if message is None:
        cfg = load_config(CONFIG, ArmControllerConfig, [override])
        assert not cfg.pairs["left"].enabled
        return
    with pytest.raises(ConfigError, match=message):
        load_config(CONFIG, ArmControllerConfig, [override])


def test_every_arm_state_and_every_sent_command_is_on_the_bus():
    rig = ArmRig()
    sim_targets: list[JointCommand] = []
    rig.probe.subscribe(keys.sim_arm_target(SITE, "left", "slave"), JointCommand, lambda k, m: sim_targets.append(m))
    rig.start_manual()
    rig.arms[("left", "master")].hand_dq = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    t0 = rig.now_ns
    rig.run(1.0)
    for pair in ("left", "right"):
        for role in ("master", "slave"):
            states = [s for s in rig.states if (s.pair, s.role) == (pair, role) and s.t_ns > t0]
            assert len(states) == pytest.approx(100, abs=2)  # control.state_publish_hz
    modes = {s.mode for s in rig.states if s.t_ns > t0}
    assert modes == {"teach", "position"}
    sent = rig.sent("left", "slave")
    assert [t.q for t in sim_targets if t.q] == [c.q for c in sent]  # the arm got exactly what was recorded
    grippers = [c.gripper_m for c in sent]
    changes = [g for i, g in enumerate(grippers) if i == 0 or g != grippers[i - 1]]
    assert [t.gripper_m for t in sim_targets if not t.q] == changes  # gripper frames only when it changes


def test_health_reports_relay_rate_cycle_time_and_episode_counts():
    rig = ArmRig()
    health: list[Health] = []
    rig.probe.subscribe(keys.health(SITE, "arm_controller"), Health, lambda k, m: health.append(m))
    rig.start_manual()
    rig.request("left", "e1")
    rig.run_until_event("e1", "completed")
    rig.request("left", "late", age_s=2.0)
    rig.run(2.0)
    extra = health[-1].extra
    assert extra["relay_hz_left"] == pytest.approx(1.0 / DT, abs=1) and extra["relay_hz_right"] == pytest.approx(
        1.0 / DT, abs=1
    )
    assert extra["episodes_accepted"] == 1.0 and extra["episodes_completed"] == 1.0 and extra["episodes_refused"] == 1.0
    # A plan cycle is a rare, large outlier: it can pull the mean above p99, so only the max bounds both.
    assert 0.0 < extra["cycle_mean_ms"] <= extra["cycle_max_ms"]
    assert 0.0 < extra["cycle_p99_ms"] <= extra["cycle_max_ms"]
    assert extra["mode_left"] == 0.0 and extra["coordinator_alive"] == 1.0


def test_a_driver_fault_stops_its_pair_while_the_other_keeps_relaying():
    rig = ArmRig()
    rig.start_manual()
    broken = rig.node.drivers[("left", "slave")]
    broken.emergency_stop()  # pressed on the arm itself: the driver now refuses commands
    t0 = rig.now_ns
    rig.run(0.3)
    mode = rig.mode("left")
    assert mode.mode == "stopped" and mode.reason.startswith("driver_error: slave arm: refused a relay command")
    assert rig.sent("left", "slave", after_ns=t0) == []
    assert len(rig.sent("right", "slave", "relay", after_ns=t0)) == pytest.approx(0.3 / DT, abs=1)
    assert rig.node.health_extra()["driver_errors"] == 1.0
    broken.resume()
    broken.enable()
    broken.set_mode(ArmMode.POSITION)
    rig.stop(active=False, source="console")  # the operator acknowledges
    rig.run_until_mode("left", "manual", timeout_s=2.0)


def test_the_module_entry_point_refuses_a_bad_config_with_exit_status_2():
    out = subprocess.run(
        [sys.executable, "-m", "services.arm_controller", "--config", str(CONFIG), "--set", "relay.ramp_s=0"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert out.returncode == 2
    assert "relay.ramp_s" in out.stderr
