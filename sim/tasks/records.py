"""What a trial reports: typed records with sim-time stamps, and the sub-goal it is waiting for.

Records mirror `TaskEvent` kinds (start, subgoal, progress, error, stop, end) and map onto it with
`as_task_event`; `object_name` there is the object-table class (what perception localizes, e.g.
"test_tube"), while the instance ("test_tube_2") is named in `subgoal`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from common.messages import TaskEvent
from sim.world import Pair

RecordKind = Literal["start", "subgoal", "progress", "error", "stop", "end"]
ErrorKind = Literal["misgrasp", "drop", "misplacement", "collision", "timeout"]
Action = Literal["grasp", "lift", "place"]


@dataclass(frozen=True, slots=True)
class Subgoal:
    """The next step: `action` on `item` by `pair`, reaching for `target` (the item, or a goal's host)."""

    action: Action
    item: str
    target: str
    target_kind: str
    pair: Pair
    goal: str = ""

    @property
    def text(self) -> str:
        return f"place {self.item} in {self.goal}" if self.action == "place" else f"{self.action} {self.item}"


@dataclass(frozen=True, slots=True)
class TaskRecord:
    """One trial event at sim time `t_s` (s). `progress` is the task progress after it, in [0, 1]."""

    t_s: float
    kind: RecordKind
    progress: float
    subgoal: str = ""
    object_name: str = ""
    pair: str = ""
    success: bool | None = None
    error: ErrorKind | None = None
    detail: str = ""

    def as_task_event(self, *, t_ns: int, participant: str, group: str, task: int, trial: int) -> TaskEvent:
        """The TaskEvent for this record; an error's kind leads its detail ("drop: …")."""
        return TaskEvent(
            t_ns=t_ns,
            participant=participant,
            group=group,
            task=task,
            trial=trial,
            kind=self.kind,
            progress=self.progress,
            subgoal=self.subgoal,
            object_name=self.object_name,
            pair=self.pair,
            success=self.success,
            detail=f"{self.error}: {self.detail}" if self.error else self.detail,
        )
