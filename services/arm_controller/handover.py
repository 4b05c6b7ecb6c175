"""The control-handover state machine of one pair, and the checks an AssistRequest passes before any command.

Modes follow `ControlMode`: manual (relay), aligning (guard, then ramp into relay), assist (trajectory),
holding (watchdog: the slave holds its last command), stopped (stop ramp, then held). Every change is a
`ControlMode` with its reason. A refused request names its code first: `"stale_target: target 'red_block'
is 0.82 s old (limit 0.50 s)"`, so a reader can split on the first colon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from common.messages import AssistRequest, ControlMode
from common.time import NS_PER_S
from services.arm_controller.planning import PlanRefusal, RefusalReason


class PairMode(StrEnum):
    MANUAL = "manual"
    ALIGNING = "aligning"
    ASSIST = "assist"
    HOLDING = "holding"
    STOPPED = "stopped"


# A pair enters an assist only from manual, and leaves it only through aligning (completed) or stopped.
_ALLOWED: dict[PairMode, frozenset[PairMode]] = {
    PairMode.MANUAL: frozenset({PairMode.HOLDING, PairMode.ASSIST, PairMode.STOPPED}),
    PairMode.ALIGNING: frozenset({PairMode.ALIGNING, PairMode.MANUAL, PairMode.HOLDING, PairMode.STOPPED}),
    PairMode.HOLDING: frozenset({PairMode.HOLDING, PairMode.ALIGNING, PairMode.STOPPED}),
    PairMode.ASSIST: frozenset({PairMode.ALIGNING, PairMode.STOPPED}),
    PairMode.STOPPED: frozenset({PairMode.STOPPED, PairMode.ALIGNING}),
}


class HandoverState:
    """The mode of one pair; `set` returns the ControlMode to publish when the mode or its phase changes."""

    def __init__(self, pair: str) -> None:
        self.pair = pair
        self.mode = PairMode.ALIGNING
        self.phase = ""
        self.reason = ""
        self.episode_id = ""
        self.changes = 0

    def set(self, mode: PairMode, phase: str, reason: str, now_ns: int, episode_id: str = "") -> ControlMode | None:
        """Move to (mode, phase); a phase names a sub-state (e.g. aligning "gap" vs "ramp")."""
        if (mode, phase) == (self.mode, self.phase) and self.changes:
            return None
        if self.changes and mode not in _ALLOWED[self.mode]:
            raise RuntimeError(f"pair {self.pair}: no handover from {self.mode} to {mode} ({reason})")
        self.mode, self.phase, self.reason, self.episode_id = mode, phase, reason, episode_id
        self.changes += 1
        return ControlMode(t_ns=now_ns, pair=self.pair, mode=mode.value, reason=reason, episode_id=episode_id)


class AssistRefusalCode(StrEnum):
    INVALID_REQUEST = "invalid_request"
    STOP_ACTIVE = "stop_active"
    PAIR_BUSY = "pair_busy"
    STALE_TARGET = "stale_target"
    TRAJECTORY_MODE = "trajectory_mode"  # the slave did not report position (trajectory) mode
    NO_IK = "no_ik"
    JOINT_LIMITS = "joint_limits"
    WORKSPACE = "workspace"
    TRAJECTORY = "trajectory"


_FROM_PLANNER = {
    RefusalReason.INVALID_TARGET: AssistRefusalCode.INVALID_REQUEST,
    RefusalReason.JOINT_LIMITS: AssistRefusalCode.JOINT_LIMITS,
    RefusalReason.WORKSPACE: AssistRefusalCode.WORKSPACE,
    RefusalReason.NO_IK: AssistRefusalCode.NO_IK,
    RefusalReason.TRAJECTORY: AssistRefusalCode.TRAJECTORY,
}


@dataclass(frozen=True)
class AssistRefusal:
    code: AssistRefusalCode
    message: str

    @property
    def reason(self) -> str:
        return f"{self.code.value}: {self.message}"

    @classmethod
    def from_plan(cls, refusal: PlanRefusal) -> AssistRefusal:
        return cls(_FROM_PLANNER[refusal.reason], refusal.message)


def check_request(
    req: AssistRequest, key_pair: str, pairs: frozenset[str], now_ns: int, max_age_s: float, future_s: float
) -> AssistRefusal | None:
    """The request's own validity and its target's freshness (event time now_ns), before any state is consulted."""
    invalid = AssistRefusalCode.INVALID_REQUEST
    if not req.episode_id.strip():
        return AssistRefusal(invalid, "episode_id is empty")
    if req.pair != key_pair:
        return AssistRefusal(invalid, f"request for pair {req.pair!r} arrived on pair {key_pair!r}'s key")
    if req.pair not in pairs:
        return AssistRefusal(invalid, f"pair {req.pair!r} is not configured here (pairs: {', '.join(sorted(pairs))})")
    for name, v in (("p_object", req.p_object), ("approach_offset", req.approach_offset)):
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            return AssistRefusal(invalid, f"{name} must be 3 finite coordinates (m), got {v}")
    age_s = (now_ns - req.target_t_ns) / NS_PER_S
    if age_s < -future_s:
        return AssistRefusal(invalid, f"target time is {-age_s:.3f} s in the future (tolerance {future_s:.3f} s)")
    if age_s > max_age_s:
        return AssistRefusal(
            AssistRefusalCode.STALE_TARGET, f"target {req.object_name!r} is {age_s:.2f} s old (limit {max_age_s:.2f} s)"
        )
    return None
