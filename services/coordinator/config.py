"""The coordinator's typed configuration: trigger parameters, the task rule, episode limits, offsets, policies.

Everything is validated when the TOML is decoded (`common.config.load_config`), so the core never sees a
θ outside [0, 1], a negative duration or an offset that is not three finite numbers.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal

import msgspec

from common.config import ServiceConfig

PolicyName = Literal["manual", "geometry", "affect"]
Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
# Upper bounds exclude inf (and msgspec refuses NaN for any bounded float).
Seconds = Annotated[float, msgspec.Meta(ge=0.0, le=3600.0)]
PositiveSeconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)]
Metres = Annotated[float, msgspec.Meta(gt=0.0, le=1.0)]
OFFSET_LIMIT_M = 0.5  # an approach offset beyond half a metre is a typo
OffsetComponent = Annotated[float, msgspec.Meta(ge=-OFFSET_LIMIT_M, le=OFFSET_LIMIT_M)]
Offset = tuple[OffsetComponent, OffsetComponent, OffsetComponent]

_OBJECT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_INSTANCE_SUFFIX = re.compile(r"_\d+$")


class AffectPolicyConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """eq. affect-trigger: θ, H, g, C (group C)."""

    theta: Probability = 0.5
    hold_s: Seconds = 1.0  # H: the paper holds for one second
    max_gap_s: Seconds = 0.5  # g: five missed estimates at 10 Hz
    cooldown_s: Seconds = 10.0  # C


class GeometryPolicyConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The task rule of group B (services/coordinator/policies/geometry.py describes it)."""

    radius_m: Metres = 0.06  # slave TCP within this distance of the pending sub-goal's object ...
    dwell_s: PositiveSeconds = 3.0  # ... for this long without task progress
    target_max_age_s: PositiveSeconds = 1.0  # an older object position is no evidence of lingering
    max_failed_grasps: Annotated[int, msgspec.Meta(ge=1, le=100)] = 2  # or this many failed grasps on it
    failure_details: list[str] = msgspec.field(default_factory=lambda: ["drop", "misgrasp"])
    cooldown_s: Seconds = 10.0
    # the slave states it reads, per arm and second: the drivers publish 100 Hz, a dwell lasts seconds
    arm_rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 20.0

    def __post_init__(self) -> None:
        if not self.failure_details or any(not d.strip() for d in self.failure_details):
            raise ValueError(f"geometry.failure_details must list non-empty error details, got {self.failure_details}")


class EpisodeConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Limits of one assist episode and the services it needs."""

    level: Literal["low", "medium", "high"] = "medium"  # the paper's fixed medium assistance
    target_max_age_s: PositiveSeconds = 0.5  # freshness limit of a perception target
    target_query_timeout_s: Annotated[float, msgspec.Meta(gt=0.0, le=2.0)] = 0.2  # blocks the service thread
    answer_timeout_s: PositiveSeconds = 1.0  # no accept or refusal within this → aborted
    max_duration_s: PositiveSeconds = 20.0  # accepted or running longer than this → aborted
    tick_s: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.05  # resolution of the timeouts above
    perception_service: str = "perception"
    arm_controller_service: str = "arm_controller"


class TaskOffsets(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The approach offset d_A of one task (eq. tcp_target_position), with per-object-class overrides."""

    task: Annotated[int, msgspec.Meta(ge=1)]
    name: str = ""
    approach_offset: Offset
    objects: dict[str, tuple[float, float, float]] = msgspec.field(default_factory=dict)
    # an offset that points down into an object (an upright tube: the fingers round its top) stops with the TCP
    # this high in the base frame (the table at z = 0): the same tube lying on the table is approached from
    # just above it, not from inside the table
    min_tcp_z_m: Annotated[float, msgspec.Meta(ge=0.0, le=OFFSET_LIMIT_M)] = 0.02

    def __post_init__(self) -> None:
        for name, offset in self.objects.items():  # checked here, so that the error names the object
            if not _OBJECT_NAME.match(name):
                raise ValueError(f"task {self.task}: object class {name!r} must be an identifier like 'red_block'")
            if not all(math.isfinite(c) and abs(c) <= OFFSET_LIMIT_M for c in offset):
                raise ValueError(
                    f"task {self.task}: offset of {name!r} is {list(offset)}; need three finite values "
                    f"within ±{OFFSET_LIMIT_M:g} m"
                )

    def offset_for(self, object_name: str) -> tuple[float, float, float]:
        """The object's own offset, else its class's ('test_tube_3' → 'test_tube'), else the task's."""
        for name in (object_name, _INSTANCE_SUFFIX.sub("", object_name)):
            if name in self.objects:
                return self.objects[name]
        return self.approach_offset


def floored_offset(
    offset: tuple[float, float, float], min_tcp_z_m: float, object_z_m: float
) -> tuple[float, float, float]:
    """A downward offset (into the object) stopped where the TCP would go below `min_tcp_z_m` for an object
    localized at height `object_z_m` (base frame); other offsets as they are."""
    dx, dy, dz = offset
    return (dx, dy, max(dz, min_tcp_z_m - object_z_m)) if dz < 0.0 else (dx, dy, dz)


def _paper_tasks() -> list[TaskOffsets]:
    # Top-down pre-grasp heights above the object centre (deploy/config/coordinator.toml explains them).
    return [
        TaskOffsets(
            task=1,
            name="blocks into the pink cup",
            approach_offset=(0.0, 0.0, 0.02),
            objects={"pink_cup": (0.0, 0.0, 0.05)},
        ),
        TaskOffsets(
            task=2,
            name="test tubes into the rack",
            approach_offset=(0.0, 0.0, 0.03),
            objects={"tube_rack": (0.0, 0.0, 0.03), "test_tube": (0.0, 0.0, -0.03)},
        ),
        TaskOffsets(
            task=3,
            name="red block into a held test tube",
            approach_offset=(0.0, 0.0, 0.02),
            objects={"test_tube": (0.0, 0.0, 0.03)},
        ),
    ]


def _paper_groups() -> dict[str, PolicyName]:
    return {"A": "manual", "B": "geometry", "C": "affect"}


class CoordinatorConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """`deploy/config/coordinator.toml`."""

    operator: str = "*"  # the estimator's operator key segment; '*' follows whoever is estimated
    groups: dict[str, PolicyName] = msgspec.field(default_factory=_paper_groups)
    participants: dict[str, PolicyName] = msgspec.field(default_factory=dict)  # overrides the group's policy
    affect: AffectPolicyConfig = msgspec.field(default_factory=AffectPolicyConfig)
    geometry: GeometryPolicyConfig = msgspec.field(default_factory=GeometryPolicyConfig)
    episode: EpisodeConfig = msgspec.field(default_factory=EpisodeConfig)
    tasks: list[TaskOffsets] = msgspec.field(default_factory=_paper_tasks)

    def __post_init__(self) -> None:
        ids = [t.task for t in self.tasks]
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            raise ValueError(f"tasks {repeated} are configured more than once")

    def policy_for(self, participant: str, group: str) -> PolicyName | None:
        """The participant's own policy, else the group's; None when neither is configured."""
        return self.participants.get(participant) or self.groups.get(group)

    def task_offsets(self, task: int) -> TaskOffsets | None:
        return next((t for t in self.tasks if t.task == task), None)
