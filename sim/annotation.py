"""Retrospective self-annotation, as the paper's participants did it after each task.

A rule flags moments of the recording: latent state shifts (a little after the shift, when the change shows),
task errors, and assistance start and end. The review also checks in at `checkins_per_trial` evenly spread
moments (one jittered check-in per stretch of the trial) so that every trial has annotations across its whole
progress, as the paper's per-bin curves need. Moments closer than `merge_s` are one flag, keeping the reason
that matters most (error > assist start > assist end > shift > check-in). At each flag the operator reports
the state they were in: the latent state with probability 1 − noise (a per-operator trait), otherwise a
plausible confusion, a state of the same category more often than a listed neighbour, and that more often
than any other.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from common.labels import AFFECT_STATES, CATEGORY_OF
from services.study.tables import AnnotationRow, Annotations
from sim.operator.affect import StateTimeline
from sim.operator.config import AnnotationConfig
from sim.operator.traits import OperatorTraits

# The rows are the study dataset's own (annotations.csv), so the simulator writes what the tools read.
ANNOTATION_COLUMNS: tuple[str, ...] = tuple(c.name for c in Annotations.COLUMNS)
FLAG_REASONS: tuple[str, ...] = ("error", "assist_start", "assist_end", "shift", "checkin")  # by priority


@dataclass(frozen=True, slots=True)
class Flag:
    """A moment the review stops at: seconds from trial start and why."""

    t_s: float
    reason: str


def flag_moments(
    timeline: StateTimeline,
    duration_s: float,
    rng: np.random.Generator,
    config: AnnotationConfig,
    *,
    errors_s: Iterable[float] = (),
    assist_starts_s: Iterable[float] = (),
    assist_ends_s: Iterable[float] = (),
) -> list[Flag]:
    """The flagged moments of one trial in time order; all times are seconds from trial start."""
    if duration_s <= 0:
        raise ValueError(f"trial duration must be positive, got {duration_s} s")
    lo, hi = config.shift_lag_s
    flags = [Flag(t + float(rng.uniform(lo, hi)), "shift") for t, _ in timeline.shifts()]
    flags += [Flag(float(t), "error") for t in errors_s]
    flags += [Flag(float(t), "assist_start") for t in assist_starts_s]
    flags += [Flag(float(t), "assist_end") for t in assist_ends_s]
    n = config.checkins_per_trial
    flags += [Flag((k + float(rng.uniform(0.25, 0.75))) * duration_s / n, "checkin") for k in range(n)]
    flags = sorted((f for f in flags if 0.0 <= f.t_s <= duration_s), key=lambda f: f.t_s)
    return _merged(flags, config.merge_s)


def _merged(flags: list[Flag], merge_s: float) -> list[Flag]:
    out: list[Flag] = []
    for flag in flags:
        if out and flag.t_s - out[-1].t_s < merge_s:
            if FLAG_REASONS.index(flag.reason) < FLAG_REASONS.index(out[-1].reason):
                out[-1] = Flag(out[-1].t_s, flag.reason)
            continue
        out.append(flag)
    return out


def confusion_weights(config: AnnotationConfig) -> np.ndarray:
    """Row r: relative odds of reporting each state by mistake when the latent state is AFFECT_STATES[r]."""
    n = len(AFFECT_STATES)
    w = np.full((n, n), config.other)
    for i, a in enumerate(AFFECT_STATES):
        for j, b in enumerate(AFFECT_STATES):
            if CATEGORY_OF[a] == CATEGORY_OF[b]:
                w[i, j] = config.same_category
    for a, b in config.neighbours:
        i, j = AFFECT_STATES.index(a), AFFECT_STATES.index(b)
        w[i, j] = w[j, i] = max(w[i, j], config.adjacent)
    np.fill_diagonal(w, 0.0)
    return w


def annotate(
    flags: Sequence[Flag],
    true_states: StateTimeline,
    traits: OperatorTraits,
    rng: np.random.Generator,
    config: AnnotationConfig,
    *,
    group: str,
    task: int,
    trial: int,
) -> list[AnnotationRow]:
    """One row per flag: the state the operator reports for that moment."""
    weights = confusion_weights(config)
    rows = []
    for flag in flags:
        k = AFFECT_STATES.index(true_states.at(flag.t_s))
        if rng.random() < traits.annotation_noise and weights[k].sum() > 0:
            k = int(rng.choice(len(AFFECT_STATES), p=weights[k] / weights[k].sum()))
        rows.append(AnnotationRow(traits.participant, group, task, trial, round(flag.t_s, 3), AFFECT_STATES[k]))
    return rows
