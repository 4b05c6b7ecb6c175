"""Annotation-to-prediction matching: nearest within the tolerance, ties to the earlier, same trial only."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.study.matching import match_nearest


def _match(a_trial, a_t, p_trial, p_t, tol=3.0):
    return match_nearest(np.array(a_trial), np.array(a_t, float), np.array(p_trial), np.array(p_t, float), tol)


def test_each_annotation_takes_the_nearest_prediction_of_its_trial():
    m = _match([0, 0], [2.3, 2.8], [0, 0, 0, 0], [0.0, 1.0, 2.0, 3.0])
    assert m.prediction.tolist() == [2, 3]
    np.testing.assert_allclose(m.distance_s, [0.3, 0.2])


def test_a_tie_goes_to_the_earlier_prediction():
    m = _match([0], [10.5], [0, 0], [11.0, 10.0])
    assert m.prediction.tolist() == [1]  # index of t = 10.0 in the given (unsorted) order


def test_a_tie_between_decimal_times_goes_to_the_earlier_prediction_despite_rounding():
    # 0.2 − 0.1 = 0.1 and 0.3 − 0.2 = 0.09999999999999998 in floats: still a tie
    m = _match([0, 0, 0], [0.2, 0.4, 12.7], [0, 0, 0, 0, 0], [0.1, 0.3, 0.5, 12.2, 13.2])
    assert m.prediction.tolist() == [0, 1, 3]


def test_beyond_the_tolerance_there_is_no_match_but_the_annotation_is_counted():
    m = _match([0, 0], [5.0, 9.0], [0, 0], [0.0, 10.0])
    assert m.prediction.tolist() == [-1, 1]
    assert m.n_beyond_tolerance == 1 and m.n_without_predictions == 0
    assert m.coverage == 0.5


def test_exactly_the_tolerance_still_matches_despite_rounding():
    m = _match([0], [10.1], [0], [13.1])  # 13.1 − 10.1 = 3.0000000000000004
    assert m.prediction.tolist() == [0]


def test_a_prediction_of_another_trial_is_never_matched():
    m = _match([0, 1], [5.0, 5.0], [1, 2], [5.0, 5.0])
    assert m.prediction.tolist() == [-1, 0]
    assert m.n_without_predictions == 1


def test_matches_are_independent_so_one_prediction_can_serve_two_annotations():
    m = _match([3, 3], [4.9, 5.1], [3], [5.0])
    assert m.prediction.tolist() == [0, 0]


def test_no_predictions_leaves_every_annotation_unmatched():
    m = _match([0, 0], [1.0, 2.0], [], [])
    assert m.prediction.tolist() == [-1, -1] and m.coverage == 0.0


def _brute_force(a_trial, a_t, p_trial, p_t, tol):
    out = []
    for k, t in zip(a_trial, a_t, strict=True):
        cands = [(abs(pt - t), pt, j) for j, (pk, pt) in enumerate(zip(p_trial, p_t, strict=True)) if pk == k]
        best = min(cands, default=None)  # smallest distance, then the earlier time
        out.append(best[2] if best is not None and best[0] <= tol + 1e-9 else -1)
    return out


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 60)), max_size=30),
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 60)), max_size=40, unique=True),
    st.sampled_from([0.0, 1.0, 2.5, 3.0]),
)
def test_vectorized_matching_equals_a_brute_force_search(annotations, predictions, tol):
    a_trial = [k for k, _ in annotations]
    a_t = [t / 2 for _, t in annotations]  # half-second grid: exact ties happen
    p_trial = [k for k, _ in predictions]
    p_t = [t / 2 for _, t in predictions]
    m = _match(a_trial, a_t, p_trial, p_t, tol)
    assert m.prediction.tolist() == _brute_force(a_trial, a_t, p_trial, p_t, tol)
