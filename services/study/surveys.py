"""Post-trial survey descriptives (the paper's §Evaluation Metrics and §Post-trial Survey).

Scores are on the 11-point scale 0–10. Per group × task × item: n, mean, SD (ddof = 1), median, Q1, Q3 and
IQR = Q3 − Q1 (quantiles by linear interpolation), and the same pooled over tasks (task "all"). The composite
dominance score of a participant and task is the mean of the three control/dominance items; its descriptives
are taken over participants (the paper: C 7.47 = mean of task mastery 8.40, overall control 7.40 and steering
responsiveness 6.60).

The items the paper reports, as surveys.csv names them:
    mental_workload, physical_fatigue, adverse_affect, satisfaction      (modified NASA-TLX dimensions)
    task_mastery, overall_control, steering_responsiveness               (control and dominance)
Other snake_case items are described too; they enter no composite.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.labels import GROUPS
from services.study.files import jsonable, write_json, write_rows
from services.study.tables import Surveys

SURVEY_ITEMS: tuple[str, ...] = (
    "mental_workload",
    "physical_fatigue",
    "adverse_affect",
    "satisfaction",
    "task_mastery",
    "overall_control",
    "steering_responsiveness",
)
CONTROL_ITEMS: tuple[str, ...] = ("task_mastery", "overall_control", "steering_responsiveness")
COMPOSITE = "composite_dominance"
ALL_TASKS = "all"  # the task key of descriptives pooled over tasks

TaskKey = int | str


@dataclass(frozen=True)
class Descriptives:
    n: int
    mean: float
    sd: float  # ddof = 1; NaN for a single value
    median: float
    q1: float
    q3: float
    iqr: float  # Q3 − Q1, linear interpolation

    def as_dict(self) -> dict[str, float | int]:
        return {k: getattr(self, k) for k in ("n", "mean", "sd", "median", "q1", "q3", "iqr")}


def describe(values: np.ndarray) -> Descriptives:
    """Mean, SD (ddof = 1), median and IQR (Q3 − Q1, linear interpolation) of one sample."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) == 0:
        raise ValueError("describe() needs at least one value")
    q1, median, q3 = np.percentile(x, [25, 50, 75], method="linear")
    sd = float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
    return Descriptives(len(x), float(x.mean()), sd, float(median), float(q1), float(q3), float(q3 - q1))


@dataclass(frozen=True)
class SurveyResults:
    surveys: Surveys
    groups: tuple[str, ...]
    tasks: tuple[int, ...]
    items: tuple[str, ...]  # SURVEY_ITEMS present, in that order, then any others sorted
    cells: dict[tuple[str, TaskKey, str], Descriptives]  # (group, task or "all", item)
    composite: dict[tuple[str, TaskKey], Descriptives]  # (group, task or "all")
    composite_missing: tuple[str, ...]  # control items absent from surveys.csv
    n_incomplete: int  # (participant, task) pairs with some but not all control items: no composite


def _composites(surveys: Surveys) -> tuple[dict[tuple[str, str, int], float], int]:
    """Composite dominance per (group, participant, task): mean of the three control items when all are there."""
    answers: dict[tuple[str, str, int], dict[str, float]] = defaultdict(dict)
    for g, p, t, item, score in zip(
        surveys.group.tolist(),
        surveys.participant.tolist(),
        surveys.task.tolist(),
        surveys.item.tolist(),
        surveys.score.tolist(),
        strict=True,
    ):
        if item in CONTROL_ITEMS:
            answers[(g, p, t)][item] = score
    complete = {k: float(np.mean([a[i] for i in CONTROL_ITEMS])) for k, a in answers.items() if len(a) == 3}
    return complete, len(answers) - len(complete)


def survey_results(surveys: Surveys) -> SurveyResults:
    """Descriptives per group × task × item (and pooled over tasks), and the composite dominance score."""
    present = set(np.unique(surveys.item).tolist())
    items = tuple(i for i in SURVEY_ITEMS if i in present) + tuple(sorted(present - set(SURVEY_ITEMS)))
    groups = tuple(g for g in GROUPS if (surveys.group == g).any())
    tasks = tuple(int(t) for t in np.unique(surveys.task))
    cells: dict[tuple[str, TaskKey, str], Descriptives] = {}
    for g in groups:
        for item in items:
            m = (surveys.group == g) & (surveys.item == item)
            for t in tasks:
                if (m & (surveys.task == t)).any():
                    cells[(g, t, item)] = describe(surveys.score[m & (surveys.task == t)])
            if m.any():
                cells[(g, ALL_TASKS, item)] = describe(surveys.score[m])
    per_participant, n_incomplete = _composites(surveys)
    composite: dict[tuple[str, TaskKey], Descriptives] = {}
    for g in groups:
        for t in (*tasks, ALL_TASKS):
            values = [v for (gg, _, tt), v in per_participant.items() if gg == g and (t == ALL_TASKS or tt == t)]
            if values:
                composite[(g, t)] = describe(np.array(values))
    missing = tuple(i for i in CONTROL_ITEMS if i not in present)
    return SurveyResults(surveys, groups, tasks, items, cells, composite, missing, n_incomplete)


def surveys_json(sr: SurveyResults) -> dict[str, Any]:
    """surveys.json: groups.<G>.<task|all>.<item>.{n, mean, sd, median, q1, q3, iqr} and composite_dominance."""
    groups: dict[str, Any] = {}
    for (g, t, item), d in sr.cells.items():
        groups.setdefault(g, {}).setdefault(str(t), {})[item] = d.as_dict()
    composite: dict[str, Any] = {}
    for (g, t), d in sr.composite.items():
        composite.setdefault(g, {})[str(t)] = d.as_dict()
    return jsonable(
        {
            "scale": [0, 10],
            "items": list(sr.items),
            "expected_items": list(SURVEY_ITEMS),
            "tasks": list(sr.tasks),
            "groups": groups,
            COMPOSITE: {
                "items": list(CONTROL_ITEMS),
                "groups": composite,
                "missing_items": list(sr.composite_missing),
                "n_incomplete": sr.n_incomplete,
            },
        }
    )


def write_surveys(sr: SurveyResults, out: Path) -> list[Path]:
    """surveys.json and survey_descriptives.csv (composite rows under item composite_dominance)."""
    fields = ("n", "mean", "sd", "median", "q1", "q3", "iqr")
    rows = [(g, t, item, *(getattr(d, f) for f in fields)) for (g, t, item), d in sr.cells.items()]
    rows += [(g, t, COMPOSITE, *(getattr(d, f) for f in fields)) for (g, t), d in sr.composite.items()]
    return [
        write_json(out / "surveys.json", surveys_json(sr)),
        write_rows(out / "survey_descriptives.csv", ["group", "task", "item", *fields], rows),
    ]


def summary(sr: SurveyResults) -> str:
    """Means per item and task for each group, and the composite dominance score."""
    lines = [f"survey descriptives: {len(sr.surveys)} scores, items {', '.join(sr.items)}"]
    head = f"{'item':<26}{'task':>5}" + "".join(f"{g:>14}" for g in sr.groups)
    lines.append(head + "   (mean ± SD)")
    for item in sr.items:
        for t in (*sr.tasks, ALL_TASKS):
            cells = [sr.cells.get((g, t, item)) for g in sr.groups]
            if any(cells):
                text = "".join(f"{_mean_sd(d):>14}" for d in cells)
                lines.append(f"{item:<26}{t!s:>5}{text}")
    if sr.composite:
        text = "".join(f"{_mean_sd(sr.composite.get((g, ALL_TASKS))):>14}" for g in sr.groups)
        lines.append(f"{COMPOSITE:<26}{ALL_TASKS:>5}{text}")
    elif sr.composite_missing:
        lines.append(f"no {COMPOSITE}: surveys.csv lacks {', '.join(sr.composite_missing)}")
    if sr.n_incomplete:
        lines.append(f"{sr.n_incomplete} participant-task answers lack one of {', '.join(CONTROL_ITEMS)}: no composite")
    return "\n".join(lines)


def _mean_sd(d: Descriptives | None) -> str:
    if d is None:
        return "—"
    return f"{d.mean:.2f}" if np.isnan(d.sd) else f"{d.mean:.2f} ± {d.sd:.2f}"
