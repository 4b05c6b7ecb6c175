"""What the coordinator knows of the running trial: who, which task, and the pending sub-goal.

The task-event contract (simulator and experimenter console, TaskEvent on keys.task_events):
- `start` opens a trial (participant, group, task, trial); the policy is chosen then.
- `subgoal` announces the pending sub-goal: `subgoal` (its name), `object_name` and the `pair` that handles it.
- `progress` reports task progress in [0, 1]; with a non-empty `object_name` it also names the pending sub-goal,
  and `success=True` marks that sub-goal achieved.
- `error` is a task error (`detail` e.g. "drop", "misgrasp"); `end` (with `success`), `stop` and `exit` close
  the trial.
A sub-goal is achieved when an event reports it with `success=True`, or when a different sub-goal is announced.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.messages import TaskEvent

TRIAL_CLOSING = ("end", "stop", "exit")


@dataclass(frozen=True, slots=True)
class Subgoal:
    """One step of a task: which object, handled by which arm pair."""

    name: str
    object_name: str
    pair: str

    @property
    def label(self) -> str:
        return self.name or self.object_name


@dataclass(frozen=True, slots=True)
class TrialContext:
    participant: str
    group: str
    task: int
    trial: int

    @classmethod
    def of(cls, ev: TaskEvent) -> TrialContext:
        return cls(ev.participant, ev.group, ev.task, ev.trial)

    def matches(self, ev: TaskEvent) -> bool:
        return (ev.participant, ev.task, ev.trial) == (self.participant, self.task, self.trial)

    @property
    def label(self) -> str:
        return f"{self.participant}-t{self.task}r{self.trial}"


def subgoal_of(ev: TaskEvent) -> Subgoal | None:
    """The sub-goal an event names, or None when it names none (no object or no pair)."""
    if ev.kind not in ("subgoal", "progress") or not ev.object_name or not ev.pair:
        return None
    return Subgoal(ev.subgoal, ev.object_name, ev.pair)


class TaskProgress:
    """The pending sub-goal and the task progress of one trial."""

    def __init__(self) -> None:
        self.pending: Subgoal | None = None
        self.progress = 0.0

    def update(self, ev: TaskEvent) -> Subgoal | None:
        """Applies one event of the trial; returns the sub-goal it completed (achieved or superseded), if any."""
        if ev.kind == "progress":
            self.progress = max(self.progress, ev.progress)
        named = subgoal_of(ev)
        if named is None:
            return None
        previous = self.pending
        if ev.success:
            self.pending = None if named == previous or previous is None else previous
            return named
        self.pending = named
        return previous if previous is not None and previous != named else None
