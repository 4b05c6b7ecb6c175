"""The arm controller's typed configuration: control rate, relay, assist, safety, cue and the arms of each pair.

Everything is checked when the TOML is decoded (`common.config.load_config`): a sign that is not ±1, a
negative period or an arm section no backend accepts is refused naming the field, before any arm moves.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec

from common.config import ServiceConfig
from services.arm_controller.drivers import (
    ArmDriverConfig,
    ArmRole,
    BackendUnavailableError,
    arm_config_from_mapping,
)
from services.arm_controller.limits import PlanningLimits

Pair = Literal["left", "right"]
PositiveSeconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)]
Radians = Annotated[float, msgspec.Meta(gt=0.0, le=math.pi)]
N_JOINTS = 6


class ControlConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The control loop: every cycle reads every arm, runs the core and sends the latest targets."""

    rate_hz: Annotated[float, msgspec.Meta(ge=10.0, le=1000.0)] = 200.0
    state_publish_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 100.0  # ArmState on the bus
    gripper_effort: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.5

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


class RelayConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Manual relay limits shared by both pairs."""

    max_step_rad: Radians = 0.015  # per cycle and joint (LeRobot's max_relative_target): 3 rad/s at 200 Hz
    gripper_max_step_m: Annotated[float, msgspec.Meta(gt=0.0, le=0.08)] = 0.002
    watchdog_s: PositiveSeconds = 0.1  # no master (or slave) frame for this long → the pair holds
    align_threshold_rad: Radians = 0.15  # largest master–slave joint gap the relay engages at
    ramp_s: PositiveSeconds = 0.5  # blend from the slave's hold pose into the master's over this long


class AssistConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Assist episodes: target freshness, execution bounds and the services they need."""

    target_max_age_s: PositiveSeconds = 0.5
    target_future_s: Annotated[float, msgspec.Meta(ge=0.0, le=10.0)] = 0.05  # clock skew tolerated
    tracking_error_max_rad: Radians = 0.2  # |measured − commanded| beyond this aborts the episode
    progress_period_s: PositiveSeconds = 0.1  # AssistEvent running with progress at most this often
    coordinator_service: str = "coordinator"  # its liveliness lost during an episode stops the episode
    limits: PlanningLimits = msgspec.field(default_factory=PlanningLimits)


class SafetyConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Which OperatorStop sources are safety-level: those also e-stop the backends (no ramp)."""

    estop_sources: list[str] = msgspec.field(default_factory=lambda: ["estop", "safety"])
    limit_margin_rad: Annotated[float, msgspec.Meta(ge=0.0, le=0.1)] = 1e-4  # commands stay this far inside


class CueConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The "vibrate" display cue as a small wrist oscillation of a driven master (during an assist)."""

    enabled: bool = True
    joint: Annotated[int, msgspec.Meta(ge=1, le=N_JOINTS)] = 6
    amplitude_rad: Annotated[float, msgspec.Meta(ge=0.0, le=0.1)] = 0.02
    frequency_hz: Annotated[float, msgspec.Meta(gt=0.0, le=20.0)] = 8.0
    duration_s: Annotated[float, msgspec.Meta(gt=0.0, le=2.0)] = 0.4
    pending_s: Annotated[float, msgspec.Meta(ge=0.0, le=5.0)] = 1.0  # a cue waits this long for an assist


class GripperMapping(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Master handle opening → slave gripper opening: scale·g + offset, clamped to the slave's range."""

    scale: Annotated[float, msgspec.Meta(ge=-10.0, le=10.0)] = 1.0
    offset_m: Annotated[float, msgspec.Meta(ge=-0.1, le=0.1)] = 0.0


def _sim_arm() -> dict[str, Any]:
    return {"type": "sim"}


class PairConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """One master–slave pair: calibration (slave = sign·master + offset per joint) and its two arms.

    `master` and `slave` are arm driver sections: `type` names the backend ("sim", "piper"), the other fields
    are that backend's config; `role` is filled in here.
    """

    enabled: bool = True  # false leaves the pair out (a one-pair rig)
    offsets_rad: tuple[float, ...] = (0.0,) * N_JOINTS
    signs: tuple[int, ...] = (1,) * N_JOINTS
    gripper: GripperMapping = msgspec.field(default_factory=GripperMapping)
    master: dict[str, Any] = msgspec.field(default_factory=_sim_arm)
    slave: dict[str, Any] = msgspec.field(default_factory=_sim_arm)

    def __post_init__(self) -> None:
        if len(self.offsets_rad) != N_JOINTS or not all(
            math.isfinite(o) and abs(o) <= math.pi for o in self.offsets_rad
        ):
            raise ValueError(f"offsets_rad must be {N_JOINTS} finite values within ±π rad, got {self.offsets_rad}")
        if len(self.signs) != N_JOINTS or any(s not in (-1, 1) for s in self.signs):
            raise ValueError(f"signs must be {N_JOINTS} values, each 1 or -1, got {self.signs}")
        for role in ArmRole:
            self.driver_config(role)  # refuses an arm section its backend does not accept, naming it

    def driver_config(self, role: ArmRole) -> ArmDriverConfig:
        """The typed driver config of this pair's `role` arm."""
        section = self.master if role is ArmRole.MASTER else self.slave
        if "role" in section:
            raise ValueError(f"{role} arm section sets 'role'; it is implied by the section name")
        try:
            return arm_config_from_mapping({**section, "role": role.value})
        except (ValueError, BackendUnavailableError) as exc:
            raise ValueError(f"{role} arm: {exc}") from None


def _both_pairs() -> dict[Pair, PairConfig]:
    return {"left": PairConfig(), "right": PairConfig()}


class ArmControllerConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """`deploy/config/arm_controller.toml`."""

    control: ControlConfig = msgspec.field(default_factory=ControlConfig)
    relay: RelayConfig = msgspec.field(default_factory=RelayConfig)
    assist: AssistConfig = msgspec.field(default_factory=AssistConfig)
    safety: SafetyConfig = msgspec.field(default_factory=SafetyConfig)
    cue: CueConfig = msgspec.field(default_factory=CueConfig)
    pairs: dict[Pair, PairConfig] = msgspec.field(default_factory=_both_pairs)

    def __post_init__(self) -> None:
        if not any(p.enabled for p in self.pairs.values()):
            raise ValueError("no pair is enabled: enable at least one of pairs.left, pairs.right")
        if self.assist.limits.n_joints != N_JOINTS:
            raise ValueError(f"assist.limits describe {self.assist.limits.n_joints} joints, the arms have {N_JOINTS}")
