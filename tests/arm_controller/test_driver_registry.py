"""Backends are chosen by type name with typed, validated configs (LeRobot style)."""

import msgspec
import pytest

from services.arm_controller.drivers import (
    ArmCapabilities,
    ArmDriver,
    ArmDriverConfig,
    ArmMode,
    ArmRole,
    BackendUnavailableError,
    PiperArm,
    PiperArmConfig,
    arm_backend,
    arm_config_from_mapping,
    make_arm_driver,
    modes_for_role,
    register_arm_backend,
)


class BenchArmConfig(ArmDriverConfig, frozen=True, kw_only=True):
    rate_hz: float = 50.0


class BenchArm(ArmDriver):
    """The smallest backend the registry accepts: only its wiring is tested, its hooks never run."""

    @property
    def capabilities(self) -> ArmCapabilities:
        return ArmCapabilities(6, False, False, self.config.rate_hz, 0.0, modes_for_role(self.role, False))

    def _open(self): ...
    def _close(self): ...
    def _read_state(self): ...
    def _send_joints(self, q): ...
    def _send_gripper(self, opening_m, effort): ...
    def _send_mode(self, mode): ...
    def _send_enable(self, enabled): ...
    def _send_emergency_stop(self): ...
    def _send_resume(self): ...


register_arm_backend("bench-test", BenchArmConfig, BenchArm)


def test_piper_is_registered_with_its_typed_config():
    backend = arm_backend("piper")
    assert backend.config_type is PiperArmConfig
    assert backend.factory is PiperArm


def test_config_mapping_builds_a_typed_piper_config():
    config = arm_config_from_mapping(
        {"type": "piper", "role": "master", "channel": "can_left_master", "master_runtime_motion_output": True}
    )
    assert isinstance(config, PiperArmConfig)
    assert config.role is ArmRole.MASTER
    assert config.channel == "can_left_master"
    assert config.limits.upper_rad[1] == 3.14


def test_config_mapping_takes_custom_limits():
    config = arm_config_from_mapping(
        {"type": "piper", "role": "slave", "limits": {"lower_rad": [-1.0] * 6, "upper_rad": [1.0] * 6}}
    )
    assert config.limits.lower_rad == (-1.0,) * 6
    assert config.limits.gripper_max_m == 0.08


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"role": "slave", "speed_percent": "fast"}, "speed_percent"),
        ({"role": "slave", "speed_percent": 150}, "speed_percent = 150 must be 0…100"),
        ({"role": "leader"}, "role"),
        ({"channel": "can0"}, "role"),
        ({"role": "slave", "limits": {"lower_rad": [0.0] * 5}}, "5 lower bounds"),
    ],
)
def test_bad_config_fields_are_refused_naming_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        arm_config_from_mapping({"type": "piper", **fields})


def test_config_without_type_or_with_unknown_type_is_refused():
    with pytest.raises(ValueError, match="needs a 'type' field"):
        arm_config_from_mapping({"role": "slave"})
    with pytest.raises(BackendUnavailableError, match=r"unknown arm backend 'kuka'; known: .*piper"):
        arm_config_from_mapping({"type": "kuka", "role": "slave"})


def test_make_arm_driver_builds_an_unconnected_driver_for_the_config():
    arm = make_arm_driver(PiperArmConfig(role=ArmRole.SLAVE, channel="can3"))
    assert isinstance(arm, PiperArm)
    assert not arm.is_connected


def test_a_registered_backend_is_built_from_its_mapping():
    config = arm_config_from_mapping({"type": "bench-test", "role": "slave", "rate_hz": 25})
    arm = make_arm_driver(config)
    assert isinstance(arm, BenchArm)
    assert arm.capabilities.command_rate_hz_max == 25.0
    assert arm.capabilities.modes == {ArmMode.IDLE, ArmMode.POSITION}


def test_a_type_name_cannot_be_taken_by_a_second_backend():
    with pytest.raises(ValueError, match="already registered"):
        register_arm_backend("piper", BenchArmConfig, BenchArm)


def test_config_without_a_backend_is_refused():
    class OrphanConfig(ArmDriverConfig, frozen=True, kw_only=True):
        pass

    with pytest.raises(BackendUnavailableError, match="OrphanConfig"):
        make_arm_driver(OrphanConfig(role=ArmRole.SLAVE))


def test_configs_are_frozen():
    config = PiperArmConfig(role=ArmRole.SLAVE)
    with pytest.raises(AttributeError):
        config.channel = "can9"
    assert msgspec.to_builtins(config)["role"] == "slave"
