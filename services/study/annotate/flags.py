"""The rules that flag candidate state-shift moments of a recording for the participant's review.

A moment is flagged when the estimator's category changes (and the new one holds for `category_hold_s`), when
the mean heart rate or a forearm's motion activity changes sharply (by `hr_jump_bpm` / `motion_jump` against
any value of the preceding `hr_window_s` / `motion_window_s`), at a task error, and where an assist episode
starts running and where it ends. Feature jumps in the first `settle_s` of a trial are sensor warm-up, not
the participant. Identical candidates are one; candidates closer than `min_spacing_s` to the flag before them
join it (its first reason of each kind, ordered by priority), so consecutive flags are at least
`min_spacing_s` apart.
All of this is a pure function of the messages: event time in, flags out.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from common.labels import AFFECT_CATEGORIES
from common.messages import AffectEstimate, AssistEvent, Message, MotionFeatureVector, PhysioFeatureVector, TaskEvent

NS = 1_000_000_000
REASON_KINDS: tuple[str, ...] = (
    "error", "assist_start", "assist_end", "category_change", "hr_change", "motion_change",
)  # by priority  # fmt: skip
_TRIAL_ENDS = ("end", "stop", "exit")
_EPISODE_ENDS = ("completed", "aborted")


@dataclass(frozen=True)
class FlagRules:
    min_spacing_s: float = 5.0
    category_hold_s: float = 1.0
    hr_jump_bpm: float = 10.0
    hr_window_s: float = 5.0
    motion_jump: float = 0.5  # activity is the share of samples in motion, 0–1
    motion_window_s: float = 2.0
    settle_s: float = 3.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (value >= 0 and np.isfinite(value)):
                raise ValueError(f"flag rule {name} must be a non-negative number, got {value}")


@dataclass(frozen=True, slots=True)
class Trial:
    participant: str
    group: str
    task: int
    trial: int
    t0_ns: int
    t1_ns: int
    finished: bool  # False: the recording stops before the trial's end event; it runs to the last message

    def t_s(self, t_ns: int) -> float:
        return (t_ns - self.t0_ns) / NS

    def contains(self, t_ns: int) -> bool:
        return self.t0_ns <= t_ns <= self.t1_ns


@dataclass(frozen=True, slots=True)
class Reason:
    kind: str  # one of REASON_KINDS
    detail: str  # for people: "productive → adverse", "62 → 78 bpm", "right arm, pink_cup"
    t_ns: int = 0  # when it happened (a flag's later reasons come after the flag's own time)


@dataclass(frozen=True, slots=True)
class Flag:
    trial: Trial
    t_ns: int
    reasons: tuple[Reason, ...] = field(default_factory=tuple)

    @property
    def t_s(self) -> float:
        return round(self.trial.t_s(self.t_ns), 3)


def trials_of(messages: Iterable[Message]) -> list[Trial]:
    """Trials from the TaskEvents: start → end/stop/exit per participant; a trial still open at the last
    message ends there (unfinished)."""
    opened: dict[str, TaskEvent] = {}
    out: list[Trial] = []
    last_ns = 0
    for msg in messages:
        last_ns = max(last_ns, msg.t_ns)
        if not isinstance(msg, TaskEvent):
            continue
        start = opened.get(msg.participant)
        if msg.kind == "start":
            opened[msg.participant] = msg
        elif start is not None and msg.kind in _TRIAL_ENDS:
            out.append(Trial(start.participant, start.group, start.task, start.trial, start.t_ns, msg.t_ns, True))
            del opened[msg.participant]
    for s in opened.values():
        out.append(Trial(s.participant, s.group, s.task, s.trial, s.t_ns, max(last_ns, s.t_ns), False))
    return sorted(out, key=lambda t: t.t0_ns)


def flag_moments(messages: Sequence[Message], rules: FlagRules = FlagRules()) -> list[Flag]:
    """The flags of every trial in the messages, in time order (see the module's docstring)."""
    flags: list[Flag] = []
    for trial in trials_of(messages):
        inside = [m for m in messages if trial.contains(m.t_ns)]
        candidates = sorted(set(_candidates(trial, inside, rules)), key=lambda r: (r.t_ns, REASON_KINDS.index(r.kind)))
        flags += _spaced(trial, candidates, int(rules.min_spacing_s * NS))
    return flags


def _candidates(trial: Trial, messages: list[Message], rules: FlagRules) -> Iterable[Reason]:
    settled = trial.t0_ns + int(rules.settle_s * NS)
    yield from _category_changes(estimates_of(trial, messages), int(rules.category_hold_s * NS))
    hr = feature_series(m for m in messages if isinstance(m, PhysioFeatureVector) and m.t_ns >= settled)
    for t, before, after in _jumps(hr.get("hr_mean_bpm", []), rules.hr_window_s, rules.hr_jump_bpm):
        yield Reason("hr_change", f"{before:.0f} → {after:.0f} bpm", t)
    for side in ("left", "right"):
        moves = (m for m in messages if isinstance(m, MotionFeatureVector) and m.side == side and m.t_ns >= settled)
        activity = feature_series(moves).get("activity", [])
        for t, before, after in _jumps(activity, rules.motion_window_s, rules.motion_jump):
            yield Reason("motion_change", f"{side} forearm, activity {before:.0%} → {after:.0%}", t)
    for m in messages:
        if isinstance(m, TaskEvent) and m.kind == "error":
            yield Reason("error", m.detail or m.subgoal or "task error", m.t_ns)
    yield from _assist_moments(messages)


def estimates_of(trial: Trial, messages: Iterable[Message]) -> list[AffectEstimate]:
    """The available estimates among `messages` that are the trial participant's."""
    estimates = [m for m in messages if isinstance(m, AffectEstimate) and m.available]
    if len({e.operator for e in estimates}) > 1:  # several operators recorded: this participant's own
        estimates = [e for e in estimates if e.operator == trial.participant]
    return estimates


def category_of_estimate(e: AffectEstimate) -> str:
    return AFFECT_CATEGORIES[int(np.argmax(e.r_categories))]


def _category_changes(estimates: list[AffectEstimate], hold_ns: int) -> Iterable[Reason]:
    """A change of the most probable category that holds for `hold_ns`, flagged where the new one began."""
    current: str | None = None
    pending: tuple[str, int] | None = None
    for e in estimates:
        category = category_of_estimate(e)
        if current is None:
            current = category
        elif category == current:
            pending = None
        else:
            if pending is None or pending[0] != category:
                pending = (category, e.t_ns)
            if e.t_ns - pending[1] >= hold_ns:
                yield Reason("category_change", f"{current} → {category}", pending[1])
                current, pending = category, None


def feature_series(vectors: Iterable[PhysioFeatureVector | MotionFeatureVector]) -> dict[str, list[tuple[int, float]]]:
    """Feature name → (t_ns, value) where the mask says it was computable."""
    out: dict[str, list[tuple[int, float]]] = {}
    for v in vectors:
        for name, value, ok in zip(v.names, v.values, v.mask, strict=True):
            if ok:
                out.setdefault(name, []).append((v.t_ns, value))
    return out


def _jumps(series: list[tuple[int, float]], window_s: float, threshold: float) -> list[tuple[int, float, float]]:
    """(t, before, after) where a value differs by ≥ threshold from one of the preceding window_s; after a jump
    the next is looked for only once the window has passed it (one change, one candidate)."""
    window_ns = int(window_s * NS)
    out: list[tuple[int, float, float]] = []
    quiet_until = -1
    first = 0  # the oldest sample still within the window
    for i, (t, value) in enumerate(series):
        while t - series[first][0] > window_ns:
            first += 1
        if t <= quiet_until:
            continue
        earlier = [v for _, v in series[first:i]]
        if not earlier:
            continue
        before = max(earlier, key=lambda v: abs(v - value))
        if abs(value - before) >= threshold:
            out.append((t, before, value))
            quiet_until = t + window_ns
    return out


def _assist_moments(messages: list[Message]) -> Iterable[Reason]:
    """Where each episode first runs, and its first completion or abort after that (several services publish
    an episode's transitions: one start and one end per episode)."""
    started: dict[str, AssistEvent] = {}
    ended: set[str] = set()
    for m in messages:
        if not isinstance(m, AssistEvent):
            continue
        where = f"{m.pair} arm" + (f", {m.object_name}" if m.object_name else "")
        if m.state == "running" and m.episode_id not in started:
            started[m.episode_id] = m
            yield Reason("assist_start", where, m.t_ns)
        elif m.state in _EPISODE_ENDS and m.episode_id in started and m.episode_id not in ended:
            ended.add(m.episode_id)
            yield Reason("assist_end", f"{where}, {m.state}", m.t_ns)


def _spaced(trial: Trial, candidates: list[Reason], spacing_ns: int) -> list[Flag]:
    groups: list[tuple[int, list[Reason]]] = []
    for reason in candidates:
        # within the spacing of the flag before, or at its very time (spacing 0): one moment, one answer
        if groups and (reason.t_ns - groups[-1][0] < spacing_ns or reason.t_ns == groups[-1][0]):
            if all(r.kind != reason.kind for r in groups[-1][1]):
                groups[-1][1].append(reason)
            continue
        groups.append((reason.t_ns, [reason]))
    order = lambda r: REASON_KINDS.index(r.kind)  # noqa: E731
    return [Flag(trial, t, tuple(sorted(reasons, key=order))) for t, reasons in groups]
