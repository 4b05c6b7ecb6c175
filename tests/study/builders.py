"""Small hand-made study datasets for the study tests."""

from __future__ import annotations

from collections.abc import Iterable

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, CATEGORY_OF
from services.study.dataset import StudyDataset
from services.study.tables import AnnotationRow, ParticipantRow, PredictionRow, SurveyRow, TrialRow


def study(
    trials: Iterable[tuple[str, str, int, int, float]],
    annotations: Iterable[tuple[str, str, int, int, float, str]] = (),
    predictions: Iterable[PredictionRow] = (),
    surveys: Iterable[tuple[str, str, int, str, float]] = (),
) -> StudyDataset:
    """A dataset from (participant, group, task, trial, duration_s) trials, completion 1; participants from them."""
    trials = [TrialRow(*t, completion=1.0) for t in trials]
    surveys = [SurveyRow(*s) for s in surveys]
    people = dict.fromkeys((r.participant, r.group) for r in [*trials, *surveys])
    dataset = StudyDataset.from_rows(
        [ParticipantRow(p, g) for p, g in people],
        trials,
        [AnnotationRow(*a) for a in annotations],
        predictions,
        surveys,
    )
    dataset.check()
    return dataset


def prediction(
    key: tuple[str, str, int, int], t_s: float, probabilities: dict[str, float], method: str = "fusion"
) -> PredictionRow:
    """A prediction with the given state probabilities; the rest of the mass spread evenly over the others."""
    rest = [s for s in AFFECT_STATES if s not in probabilities]
    left = 1.0 - sum(probabilities.values())
    p = tuple(probabilities.get(s, left / len(rest) if rest else 0.0) for s in AFFECT_STATES)
    r = tuple(sum(v for s, v in zip(AFFECT_STATES, p, strict=True) if CATEGORY_OF[s] == c) for c in AFFECT_CATEGORIES)
    return PredictionRow(*key, t_s=t_s, p=p, r=r, method=method)
