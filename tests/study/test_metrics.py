"""The confusion-matrix metrics against scikit-learn (the test-only oracle) and a hand-worked matrix."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import (
    accuracy_score,
    balanced_accuracy_score,
    confusion_matrix,
    f1_score,
    recall_score,
)

from common.labels import AFFECT_STATES
from services.study.metrics import confusion_of_labels, label_codes, scores


@st.composite
def label_sets(draw):
    k = draw(st.integers(2, len(AFFECT_STATES)))
    labels = list(AFFECT_STATES[:k])
    n = draw(st.integers(1, 120))
    y_true = draw(st.lists(st.sampled_from(labels), min_size=n, max_size=n))
    y_pred = draw(st.lists(st.sampled_from(labels), min_size=n, max_size=n))
    return labels, y_true, y_pred


@settings(max_examples=200, deadline=None)
@given(label_sets())
def test_metrics_match_scikit_learn(case):
    labels, y_true, y_pred = case
    c = confusion_of_labels(y_true, y_pred, labels)
    s = scores(c)
    np.testing.assert_array_equal(c, confusion_matrix(y_true, y_pred, labels=labels))
    assert s.accuracy == pytest.approx(accuracy_score(y_true, y_pred))
    assert s.weighted_f1 == pytest.approx(f1_score(y_true, y_pred, labels=labels, average="weighted", zero_division=0))
    assert s.macro_f1 == pytest.approx(f1_score(y_true, y_pred, labels=labels, average="macro", zero_division=0))
    np.testing.assert_allclose(s.f1, f1_score(y_true, y_pred, labels=labels, average=None, zero_division=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "y_pred contains classes not in y_true"
        assert s.balanced_accuracy == pytest.approx(balanced_accuracy_score(y_true, y_pred))
    present = s.support > 0
    np.testing.assert_allclose(
        s.recall[present], recall_score(y_true, y_pred, labels=labels, average=None, zero_division=0)[present]
    )
    assert s.weighted_recall == pytest.approx(s.accuracy)  # the self-check
    assert s.support.tolist() == [y_true.count(label) for label in labels]


def test_hand_worked_two_class_matrix():
    s = scores(np.array([[3, 1], [2, 4]]))
    f1 = [6 / 9, 8 / 11]  # 2TP / (2TP + FP + FN)
    assert s.accuracy == pytest.approx(0.7)
    np.testing.assert_allclose(s.f1, f1)
    assert s.weighted_f1 == pytest.approx((4 * f1[0] + 6 * f1[1]) / 10)
    assert s.macro_f1 == pytest.approx(sum(f1) / 2)
    assert s.balanced_accuracy == pytest.approx((3 / 4 + 4 / 6) / 2)
    np.testing.assert_allclose(s.precision, [3 / 5, 4 / 5])


def test_a_label_never_seen_nor_predicted_has_f1_zero_and_counts_in_macro_but_not_balanced():
    s = scores(np.array([[2, 0, 0], [0, 2, 0], [0, 0, 0]]))
    assert s.f1.tolist() == [1.0, 1.0, 0.0]
    assert s.macro_f1 == pytest.approx(2 / 3)
    assert s.balanced_accuracy == 1.0 and s.weighted_f1 == 1.0
    assert np.isnan(s.recall[2])


def test_an_empty_matrix_has_undefined_scores():
    s = scores(np.zeros((3, 3), dtype=int))
    assert np.isnan(s.accuracy) and np.isnan(s.weighted_f1) and np.isnan(s.balanced_accuracy)
    assert np.isnan(s.macro_f1)  # no sample: undefined, not 0


def test_label_codes_refuse_an_unknown_label():
    assert label_codes(["happy", "neutral"], AFFECT_STATES).tolist() == [2, 0]
    with pytest.raises(ValueError, match="'angry' is not one of neutral, focused"):
        label_codes(["happy", "angry"], AFFECT_STATES)
