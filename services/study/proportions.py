"""Temporal affective state proportions: the paper's §Evaluation Metrics, Table II and Fig. state_proportions.

Each annotation e of trial (i, g, t, r) gets its normalized progress P = min(100, max(0, 100·T/V)) and the 5 %
bin b = 5·⌊P/5⌋ (P = 100 counts in bin 95). Per non-empty cell (i, t, r, b) the share of each category,
S = 100·N_s/N_total over the annotations in that bin (neutral; productive = focused + happy; adverse = fatigued +
frustrated + stressed + sad). Group curves S̄(g, t, b, s) are means over the trial instances with annotations in
bin b; group totals are means over all the group's non-empty cells; empty cells enter no mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, CATEGORY_OF, GROUPS
from services.study.dataset import StudyDataset
from services.study.files import jsonable, write_json, write_rows
from services.study.metrics import label_codes
from services.study.tables import Trials

BIN_WIDTH = 5
BINS: tuple[int, ...] = tuple(range(0, 100, BIN_WIDTH))
EDGE_TOLERANCE = 1e-9  # of a bin's width; float error in 100·T/V is ~1e-14 of it
PRODUCTIVE = AFFECT_CATEGORIES.index("productive")
_CATEGORY_OF_STATE = np.array([AFFECT_CATEGORIES.index(CATEGORY_OF[s]) for s in AFFECT_STATES])


def progress_percent(t_s: np.ndarray, duration_s: np.ndarray) -> np.ndarray:
    """P = min(100, max(0, 100·T/V)), the normalized task completion percentage of an annotation."""
    return np.clip(100.0 * np.asarray(t_s, np.float64) / np.asarray(duration_s, np.float64), 0.0, 100.0)


def progress_bin(percent: np.ndarray) -> np.ndarray:
    """b = 5·⌊P/5⌋ ∈ {0, 5, …, 95}; P = 100 belongs to the last bin, 95. A P on an edge in decimal (1.15 s of
    23 s is 5 %) often comes out of the float division an ulp below it (4.999999999999999): within
    EDGE_TOLERANCE of a bin's width below an edge counts as on it."""
    bins = np.floor(np.asarray(percent) / BIN_WIDTH + EDGE_TOLERANCE)
    return np.minimum(BIN_WIDTH * bins, BINS[-1]).astype(np.int64)


@dataclass(frozen=True)
class ProportionCells:
    """The non-empty (participant, task, trial, bin) cells: S_{i,g,t,r,b,s} in percent, AFFECT_CATEGORIES order."""

    trial: np.ndarray  # row in trials.csv
    bin: np.ndarray  # b, lower bin edge in percent
    n: np.ndarray  # N_total, annotations in the cell
    share: np.ndarray  # (cells, 3)


@dataclass(frozen=True)
class GroupCurve:
    """S̄(g, t, b, s) for one group and task: (20, 3) percent, NaN in bins no trial instance reaches."""

    group: str
    task: int
    share: np.ndarray
    n_trials: np.ndarray  # (20,) trial instances averaged in each bin


@dataclass(frozen=True)
class GroupTotal:
    """A group's mean share over all its non-empty cells (Table II)."""

    group: str
    share: np.ndarray  # (3,) percent
    n_cells: int
    n_trials: int  # trial instances with at least one annotation
    n_annotations: int


@dataclass(frozen=True)
class TaskPerformance:
    """A group's trials of one task: mean completed fraction and mean duration (over all its trials.csv rows)."""

    group: str
    task: int
    n_trials: int
    mean_completion: float
    mean_duration_s: float


@dataclass(frozen=True)
class StateProportions:
    trials: Trials
    cells: ProportionCells
    curves: tuple[GroupCurve, ...]
    totals: dict[str, GroupTotal]
    relative_productive: dict[tuple[str, str], float]  # (G, H) → (S̄_G,productive / S̄_H,productive − 1)·100
    performance: tuple[TaskPerformance, ...]

    @property
    def unannotated_groups(self) -> list[str]:
        """Groups with trials but no annotation in any of them: no totals or curves, and said so."""
        return [g for g in _groups_present(self.trials.group) if g not in self.totals]


def proportion_cells(dataset: StudyDataset) -> ProportionCells:
    """S per non-empty cell from the annotations and their trials' durations."""
    trials, ann, row = dataset.trials, dataset.annotations, dataset.annotation_trial
    k = progress_bin(progress_percent(ann.t_s, trials.duration_s[row])) // BIN_WIDTH
    category = _CATEGORY_OF_STATE[label_codes(ann.state, AFFECT_STATES)]
    n_cat = len(AFFECT_CATEGORIES)
    cell = row * len(BINS) + k
    counts = np.bincount(cell * n_cat + category, minlength=len(trials) * len(BINS) * n_cat).reshape(-1, n_cat)
    total = counts.sum(axis=1)
    full = np.flatnonzero(total)
    return ProportionCells(
        trial=full // len(BINS),
        bin=(full % len(BINS)) * BIN_WIDTH,
        n=total[full],
        share=100.0 * counts[full] / total[full, None],
    )


def _groups_present(values: np.ndarray) -> list[str]:
    return [g for g in GROUPS if (values == g).any()]


def group_curves(cells: ProportionCells, trials: Trials) -> tuple[GroupCurve, ...]:
    """S̄(g, t, b, s): per group and task, the mean over trial instances with a non-empty bin b."""
    group, task = trials.group[cells.trial], trials.task[cells.trial]
    curves = []
    for g in _groups_present(group):
        for t in np.unique(task[group == g]).tolist():
            m = (group == g) & (task == t)
            k = cells.bin[m] // BIN_WIDTH
            n = np.bincount(k, minlength=len(BINS))
            sums = np.stack([np.bincount(k, cells.share[m, s], len(BINS)) for s in range(len(AFFECT_CATEGORIES))], 1)
            share = np.full(sums.shape, np.nan)
            np.divide(sums, n[:, None], out=share, where=n[:, None] > 0)
            curves.append(GroupCurve(g, int(t), share, n))
    return tuple(curves)


def group_totals(cells: ProportionCells, trials: Trials) -> dict[str, GroupTotal]:
    """Per group, the mean of S over all its non-empty (participant, task, trial, bin) cells."""
    group = trials.group[cells.trial]
    out = {}
    for g in _groups_present(group):
        m = group == g
        out[g] = GroupTotal(
            g, cells.share[m].mean(axis=0), int(m.sum()), len(np.unique(cells.trial[m])), int(cells.n[m].sum())
        )
    return out


def relative_change(value: float, reference: float) -> float:
    """(value/reference − 1)·100, in percent: the paper's (79.2/56.7 − 1)·100 % = 39.7 %; NaN if reference is 0."""
    return (value / reference - 1.0) * 100.0 if reference else float("nan")


def task_performance(trials: Trials) -> tuple[TaskPerformance, ...]:
    out = []
    for g in _groups_present(trials.group):
        for t in np.unique(trials.task[trials.group == g]).tolist():
            m = (trials.group == g) & (trials.task == t)
            out.append(
                TaskPerformance(
                    g, int(t), int(m.sum()), float(trials.completion[m].mean()), float(trials.duration_s[m].mean())
                )
            )
    return tuple(out)


def state_proportions(dataset: StudyDataset) -> StateProportions:
    """Cells, group curves, group totals, the relative productive change between groups, task performance."""
    cells = proportion_cells(dataset)
    totals = group_totals(cells, dataset.trials)
    relative = {
        (g, h): relative_change(float(totals[g].share[PRODUCTIVE]), float(totals[h].share[PRODUCTIVE]))
        for g in totals
        for h in totals
        if g != h
    }
    return StateProportions(
        dataset.trials, cells, group_curves(cells, dataset.trials), totals, relative, task_performance(dataset.trials)
    )


def _by_category(values: np.ndarray) -> dict[str, float]:
    return {c: float(v) for c, v in zip(AFFECT_CATEGORIES, values, strict=True)}


def proportions_json(sp: StateProportions) -> dict[str, Any]:
    """proportions.json: groups.<G>.total.<category>, groups.<G>.curves.<task>.<bin>.<category> (percent),
    groups.<G>.curve_trials.<task>.<bin>, relative_productive.<G>_vs_<H> (percent), performance.<G>.<task>."""
    groups: dict[str, Any] = {}
    for g, total in sp.totals.items():
        curves = [c for c in sp.curves if c.group == g]
        groups[g] = {
            "total": _by_category(total.share),
            "n_cells": total.n_cells,
            "n_trials": total.n_trials,
            "n_annotations": total.n_annotations,
            "curves": {
                str(c.task): {str(b): _by_category(c.share[k]) for k, b in enumerate(BINS) if c.n_trials[k]}
                for c in curves
            },
            "curve_trials": {
                str(c.task): {str(b): int(c.n_trials[k]) for k, b in enumerate(BINS) if c.n_trials[k]} for c in curves
            },
        }
    performance: dict[str, Any] = {}
    for p in sp.performance:
        performance.setdefault(p.group, {})[str(p.task)] = {
            "n_trials": p.n_trials,
            "mean_completion": p.mean_completion,
            "mean_duration_s": p.mean_duration_s,
        }
    return jsonable(
        {
            "bin_width_percent": BIN_WIDTH,
            "bins": list(BINS),
            "categories": list(AFFECT_CATEGORIES),
            "n_annotations": int(sp.cells.n.sum()),
            "groups": groups,
            "relative_productive": {f"{g}_vs_{h}": v for (g, h), v in sp.relative_productive.items()},
            "groups_without_annotations": sp.unannotated_groups,
            "performance": performance,
        }
    )


def write_proportions(sp: StateProportions, out: Path) -> list[Path]:
    """proportions.json and proportion_cells.csv, proportion_curves.csv, proportion_totals.csv."""
    t, c = sp.trials, sp.cells
    cats = list(AFFECT_CATEGORIES)
    cell_rows = (
        (t.participant[i], t.group[i], int(t.task[i]), int(t.trial[i]), int(b), int(n), *map(float, s))
        for i, b, n, s in zip(c.trial, c.bin, c.n, c.share, strict=True)
    )
    curve_rows = (
        (cv.group, cv.task, b, int(cv.n_trials[k]), *map(float, cv.share[k]))
        for cv in sp.curves
        for k, b in enumerate(BINS)
        if cv.n_trials[k]
    )
    total_rows = ((g.group, g.n_cells, g.n_trials, g.n_annotations, *map(float, g.share)) for g in sp.totals.values())
    return [
        write_json(out / "proportions.json", proportions_json(sp)),
        write_rows(
            out / "proportion_cells.csv",
            ["participant", "group", "task", "trial", "bin", "n_annotations", *cats],
            cell_rows,
        ),
        write_rows(out / "proportion_curves.csv", ["group", "task", "bin", "n_trials", *cats], curve_rows),
        write_rows(out / "proportion_totals.csv", ["group", "n_cells", "n_trials", "n_annotations", *cats], total_rows),
    ]


def summary(sp: StateProportions) -> str:
    """A few lines for the terminal: Table II and the relative productive changes."""
    lines = [
        f"state proportions over {BIN_WIDTH} % progress bins: {int(sp.cells.n.sum())} annotations "
        f"in {len(sp.cells.n)} non-empty cells",
        f"{'group':<6}{'productive %':>14}{'neutral %':>11}{'adverse %':>11}{'cells':>8}",
    ]
    p, n, a = (AFFECT_CATEGORIES.index(c) for c in ("productive", "neutral", "adverse"))
    for g, tot in sp.totals.items():
        s = tot.share
        lines.append(f"{g:<6}{s[p]:>14.1f}{s[n]:>11.1f}{s[a]:>11.1f}{tot.n_cells:>8}")
    if sp.unannotated_groups:
        lines.append(f"no annotations in the trials of group(s) {', '.join(sp.unannotated_groups)}")
    if sp.relative_productive:
        parts = [f"{g} vs {h} {percent_change(v)}" for (g, h), v in sp.relative_productive.items()]
        lines.append("productive, relative: " + ", ".join(parts))
    return "\n".join(lines)


def percent_change(value: float) -> str:
    """A relative change for reading: +39.7 %, or n/a where the reference share is 0."""
    return f"{value:+.1f} %" if np.isfinite(value) else "n/a (reference 0 %)"
