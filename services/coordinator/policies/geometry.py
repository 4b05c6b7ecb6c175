"""Group B: geometry-driven assistance, a task rule that ignores the operator's state.

The rule fires for the pending sub-goal (object o, handled by pair i) when either
1. lingering: the slave TCP of pair i stays within `radius_m` of o's latest position (ObjectTarget in pair i's
   base frame, no older than `target_max_age_s`) for `dwell_s` without task progress — a progress event that
   raises the task progress, or a new or achieved sub-goal, restarts the dwell; or
2. failed grasps: `max_failed_grasps` task errors on the pending sub-goal whose kind (the detail, or its part
   before the first ":") is one of `failure_details` ("drop", "misgrasp").
After firing, the rule waits `cooldown_s` before it fires again. The TCP comes from the slave's joint angles
through forward kinematics (ArmKinematics.default().fk), or from an injected `TcpSource`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from common.messages import ArmState, ObjectTarget, TaskEvent
from services.coordinator.config import GeometryPolicyConfig
from services.coordinator.policies.base import AssistCue, AssistPolicy
from services.coordinator.trial import Subgoal, TaskProgress

TcpSource = Callable[[Sequence[float]], Sequence[float]]  # joint angles (rad) → TCP position (m), base frame


def kinematic_tcp() -> TcpSource:
    """The PiPER's TCP by forward kinematics (loads Pinocchio on first use)."""
    import numpy as np

    from services.arm_controller.kinematics import ArmKinematics

    kin = ArmKinematics.default()
    return lambda q: kin.fk(np.asarray(q, dtype=float))[:3, 3]


class GeometryPolicy(AssistPolicy):
    name = "geometry"
    streams = frozenset({"arms", "targets"})

    def __init__(self, progress: TaskProgress, config: GeometryPolicyConfig, tcp: TcpSource | None = None):
        super().__init__(progress)
        self.config = config
        self._tcp = tcp
        self._targets: dict[tuple[str, str], ObjectTarget] = {}
        self._dwell_since_ns: int | None = None
        self._failures = 0
        self._subgoal: Subgoal | None = None  # the sub-goal the dwell and the failures count for
        self._last_fire_ns: int | None = None
        self._progress = progress.progress
        self._failure_details = {d.strip().lower() for d in config.failure_details}
        self.unusable_states = 0

    def on_target(self, target: ObjectTarget) -> None:
        self._targets[(target.object_name, target.pair)] = target

    def on_task(self, ev: TaskEvent) -> AssistCue | None:
        self._follow_subgoal()
        if self.progress.progress > self._progress or ev.success:
            self._progress = self.progress.progress
            self._dwell_since_ns = None  # progress: the operator is not stuck
        pending = self.progress.pending
        if ev.kind != "error" or pending is None or ev.pair not in ("", pending.pair):
            return None
        # the error's kind leads its detail ("misgrasp: left gripper closed 30 mm from ..."), see TaskEvent
        if ev.detail.split(":", 1)[0].strip().lower() not in self._failure_details:
            return None
        self._failures += 1
        if self._failures < self.config.max_failed_grasps or not self._cooled(ev.t_ns):
            return None
        reason = f"{self._failures} failed grasps of '{pending.object_name}' (limit {self.config.max_failed_grasps})"
        return self._fire(ev.t_ns, reason, pending)

    def on_arm(self, state: ArmState) -> AssistCue | None:
        self._follow_subgoal()
        pending = self.progress.pending
        if pending is None or state.role != "slave" or state.pair != pending.pair:
            return None
        distance = self._distance(state, pending)
        if distance is None or distance > self.config.radius_m:
            self._dwell_since_ns = None
            return None
        if self._dwell_since_ns is None:
            self._dwell_since_ns = state.t_ns
        dwelt_s = (state.t_ns - self._dwell_since_ns) / 1e9
        if dwelt_s < self.config.dwell_s or not self._cooled(state.t_ns):
            return None
        reason = (
            f"slave TCP lingered {dwelt_s:.1f} s within {self.config.radius_m:g} m of '{pending.object_name}' "
            f"without progress (dwell {self.config.dwell_s:g} s)"
        )
        return self._fire(state.t_ns, reason, pending)

    def _distance(self, state: ArmState, pending: Subgoal) -> float | None:
        target = self._targets.get((pending.object_name, pending.pair))
        if target is None or len(target.p_base) != 3:
            return None
        if abs(state.t_ns - target.t_ns) > self.config.target_max_age_s * 1e9:
            return None  # a stale position says nothing about where the object is now
        if self._tcp is None:
            self._tcp = kinematic_tcp()
        try:
            tcp = self._tcp(state.q)
        except ValueError:  # e.g. not six finite joint angles: no position, no evidence
            self.unusable_states += 1
            return None
        return math.dist(tcp, target.p_base)

    def _follow_subgoal(self) -> None:
        if self.progress.pending != self._subgoal:
            self._subgoal = self.progress.pending
            self._dwell_since_ns = None
            self._failures = 0

    def _cooled(self, t_ns: int) -> bool:
        return self._last_fire_ns is None or (t_ns - self._last_fire_ns) / 1e9 >= self.config.cooldown_s

    def _fire(self, t_ns: int, reason: str, pending: Subgoal) -> AssistCue:
        self._last_fire_ns = t_ns
        self._dwell_since_ns = None
        self._failures = 0
        return AssistCue(t_ns, reason, pending)
