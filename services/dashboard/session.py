"""The trial for the experimenter: who, which task, its progress, and the category shares of its estimates.

Shares count the available estimates from the trial's `start` to its close (end, stop, exit), so they are the
session's state proportions; before any trial is seen they count every estimate since the dashboard started.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from common.labels import AFFECT_CATEGORIES
from common.messages import AffectEstimate, TaskEvent
from services.dashboard.view import Trial

TRIAL_CLOSING = ("end", "stop", "exit")


def category_of_estimate(est: AffectEstimate) -> str:
    """The estimate's category, or the arg-max of its category distribution when the name is not one."""
    if est.category in AFFECT_CATEGORIES:
        return est.category
    r = est.r_categories
    if len(r) != len(AFFECT_CATEGORIES):
        return ""
    return AFFECT_CATEGORIES[max(range(len(r)), key=r.__getitem__)]


@dataclass(slots=True)
class _TrialState:
    participant: str
    group: str
    task: int
    trial: int
    start_ms: float
    end_ms: float | None = None
    progress: float = 0.0
    subgoal: str = ""
    errors: int = 0
    last_kind: str = ""
    last_detail: str = ""
    success: bool | None = None

    def is_of(self, ev: TaskEvent) -> bool:
        return (ev.participant, ev.task, ev.trial) == (self.participant, self.task, self.trial)


class TrialTracker:
    """Follows TaskEvents and counts categories while the trial runs."""

    def __init__(self) -> None:
        self._state: _TrialState | None = None
        self._counts: Counter[str] = Counter()

    def clear(self) -> None:
        self._state = None
        self._counts.clear()

    def on_task(self, ev: TaskEvent) -> None:
        t_ms = ev.t_ns / 1e6
        s = self._state
        if ev.kind == "start" or s is None or not s.is_of(ev):
            # a start, or the first event of a trial whose start this dashboard missed
            s = self._state = _TrialState(ev.participant, ev.group, ev.task, ev.trial, start_ms=t_ms)
            self._counts.clear()
        s.last_kind, s.last_detail = ev.kind, ev.detail
        if ev.kind == "progress":
            s.progress = max(s.progress, min(1.0, max(0.0, ev.progress)))
        if ev.kind in ("subgoal", "progress") and (ev.subgoal or ev.object_name):
            s.subgoal = ev.subgoal or ev.object_name
        if ev.kind == "error":
            s.errors += 1
        if ev.kind in TRIAL_CLOSING and s.end_ms is None:
            s.end_ms, s.success = t_ms, ev.success

    def on_affect(self, est: AffectEstimate) -> None:
        if not est.available or (self._state is not None and self._state.end_ms is not None):
            return
        category = category_of_estimate(est)
        if category:
            self._counts[category] += 1

    def view(self, now_ms: float) -> Trial:
        n = sum(self._counts.values())
        shares = {c: round(self._counts[c] / n, 4) if n else 0.0 for c in AFFECT_CATEGORIES}
        s = self._state
        if s is None:
            return Trial(estimates=n, shares=shares)
        end = s.end_ms if s.end_ms is not None else now_ms
        return Trial(
            participant=s.participant,
            group=s.group,
            task=s.task,
            trial=s.trial,
            running=s.end_ms is None,
            progress=s.progress,
            subgoal=s.subgoal,
            errors=s.errors,
            elapsed_s=round(max(0.0, (end - s.start_ms) / 1e3), 2),
            last_kind=s.last_kind,
            last_detail=s.last_detail,
            success=s.success,
            estimates=n,
            shares=shares,
        )
