"""The one interface every assistance policy implements: evidence in, an assistance cue out."""

from __future__ import annotations

from abc import ABC
from dataclasses import dataclass
from typing import ClassVar

from common.messages import AffectEstimate, ArmState, ObjectTarget, TaskEvent
from services.coordinator.trial import Subgoal, TaskProgress


@dataclass(frozen=True, slots=True)
class AssistCue:
    """A policy's decision to assist now: why, with which sub-goal (None when none is pending)."""

    t_ns: int  # event time of the evidence that fired the policy
    reason: str
    subgoal: Subgoal | None
    p_adverse: float | None = None


class AssistPolicy(ABC):
    """Decides when to assist. The target object and the arm pair are the pending sub-goal's (`progress`).

    The coordinator feeds every input of the running trial; a policy returns an AssistCue when it fires.
    """

    name: ClassVar[str]
    # the streams it reads beyond estimates and task events: "arms" (on_arm: the slave of the pending sub-goal's
    # pair), "targets" (on_target); the coordinator subscribes to them only while such a policy runs
    streams: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, progress: TaskProgress):
        self.progress = progress

    def on_affect(self, est: AffectEstimate) -> AssistCue | None:
        return None

    def on_task(self, ev: TaskEvent) -> AssistCue | None:
        """Called after `progress` has taken the event into account."""
        return None

    def on_arm(self, state: ArmState) -> AssistCue | None:
        return None

    def on_target(self, target: ObjectTarget) -> None:  # noqa: B027 - most policies ignore perception
        """The latest localized position of an object in a pair's base frame."""
