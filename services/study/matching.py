"""Annotation-to-prediction matching for the estimator comparison (the paper's §State estimation methods).

Each annotation is matched independently to the nearest prediction of the same trial (participant, group, task
and trial) whose timestamp differs by at most the tolerance (3 s in the paper); at equal distance the earlier
prediction wins. Vectorized: one lexicographic sort of annotations and predictions together, no Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TIME_EPSILON_S = 1e-9  # |Δt| ≤ tolerance + ε, so that 13.1 − 10.1 = 3.0000000000000004 still counts as 3 s


@dataclass(frozen=True)
class Matches:
    """For each annotation: the matched prediction's index (−1: none) and its |Δt| (NaN: trial has none)."""

    prediction: np.ndarray
    distance_s: np.ndarray

    @property
    def matched(self) -> np.ndarray:
        return self.prediction >= 0

    @property
    def n_without_predictions(self) -> int:
        """Annotations whose trial has no prediction at all."""
        return int(np.isnan(self.distance_s).sum())

    @property
    def n_beyond_tolerance(self) -> int:
        """Annotations whose nearest prediction of the trial is farther than the tolerance."""
        return int(((self.prediction < 0) & ~np.isnan(self.distance_s)).sum())

    @property
    def coverage(self) -> float:
        """Matched / total annotations (NaN without annotations)."""
        n = len(self.prediction)
        return float(self.matched.sum() / n) if n else float("nan")


def match_nearest(
    annotation_trial: np.ndarray,
    annotation_t_s: np.ndarray,
    prediction_trial: np.ndarray,
    prediction_t_s: np.ndarray,
    tolerance_s: float,
) -> Matches:
    """Nearest prediction of the same trial within `tolerance_s`, ties to the earlier one.

    Trials are given as integer ids (e.g. rows of trials.csv); prediction times must be unique within a trial.
    """
    if not tolerance_s >= 0:
        raise ValueError(f"tolerance must be ≥ 0 s, got {tolerance_s}")
    a_trial = np.asarray(annotation_trial, np.int64)
    a_t = np.asarray(annotation_t_s, np.float64)
    p_trial = np.asarray(prediction_trial, np.int64)
    p_t = np.asarray(prediction_t_s, np.float64)
    n_a, n_p = len(a_t), len(p_t)
    if n_a == 0 or n_p == 0:
        return Matches(np.full(n_a, -1, np.int64), np.full(n_a, np.nan))
    p_order = np.lexsort((p_t, p_trial))
    s_trial, s_t = p_trial[p_order], p_t[p_order]
    # predictions strictly before each annotation in (trial, t) order: an annotation sorts before a prediction
    # at the same (trial, t), so this is the left insertion point i; the candidates are i − 1 and i
    trial = np.concatenate([a_trial, s_trial])
    t = np.concatenate([a_t, s_t])
    is_pred = np.concatenate([np.zeros(n_a, np.int64), np.ones(n_p, np.int64)])
    order = np.lexsort((is_pred, t, trial))
    before = np.cumsum(is_pred[order]) - is_pred[order]
    i = np.empty(n_a, np.int64)
    i[order[is_pred[order] == 0]] = before[is_pred[order] == 0]
    prev, nxt = i - 1, np.minimum(i, n_p - 1)
    has_prev = (i > 0) & (s_trial[np.maximum(prev, 0)] == a_trial)
    has_next = (i < n_p) & (s_trial[nxt] == a_trial)
    d_prev = np.where(has_prev, a_t - s_t[np.maximum(prev, 0)], np.inf)
    d_next = np.where(has_next, s_t[nxt] - a_t, np.inf)
    # a tie goes to the earlier prediction: the two distances come from separate float subtractions, so a
    # midway annotation (0.2 s between 0.1 and 0.3 s) may find the earlier one an ulp farther
    take_prev = d_prev <= d_next + TIME_EPSILON_S
    nearest = np.where(take_prev, prev, nxt)
    distance = np.where(take_prev, d_prev, d_next)
    within = distance <= tolerance_s + TIME_EPSILON_S
    prediction = np.where(within, p_order[np.clip(nearest, 0, n_p - 1)], -1)
    return Matches(prediction, np.where(np.isinf(distance), np.nan, distance))
