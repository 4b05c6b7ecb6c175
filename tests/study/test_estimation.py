"""The estimator comparison: argmax of p̂, --merge, --choices, coverage and unmatched counts, estimation.json."""

from __future__ import annotations

import numpy as np
import pytest

from services.study.estimation import estimation_json, evaluate_methods, parse_choices, parse_merge
from tests.study.builders import prediction, study

K = ("P1", "C", 2, 1)
TIE = {"focused": 0.4, "stressed": 0.3, "sad": 0.3}  # argmax focused; stressed + sad = 0.6 after merging


def _dataset():
    return study(
        [(*K, 60.0), ("P2", "A", 2, 1, 60.0)],
        [(*K, 10.0, "sad"), (*K, 20.0, "focused"), (*K, 50.0, "neutral"), ("P2", "A", 2, 1, 10.0, "neutral")],
        [
            prediction(K, 10.0, TIE),
            prediction(K, 21.0, {"focused": 0.5, "neutral": 0.2, "stressed": 0.3}),
            prediction(K, 10.0, {"happy": 0.5, "neutral": 0.3, "stressed": 0.2}, method="qwen"),
            prediction(K, 20.0, {"focused": 0.5, "neutral": 0.2, "stressed": 0.3}, method="qwen"),
            prediction(("P2", "A", 2, 1), 10.0, {"neutral": 0.9}),
        ],
    )


def _confusion(est, method):
    labels = est.labels
    c = est.methods[method].scores.confusion
    return {(labels[i], labels[j]): int(c[i, j]) for i, j in zip(*np.nonzero(c), strict=True)}


def test_predicted_state_is_the_argmax_and_unmatched_annotations_are_counted():
    est = evaluate_methods(_dataset())
    assert est.labels == ("neutral", "focused", "happy", "fatigued", "frustrated", "stressed", "sad")
    fusion = est.methods["fusion"]
    assert _confusion(est, "fusion") == {("sad", "focused"): 1, ("focused", "focused"): 1, ("neutral", "neutral"): 1}
    assert fusion.matches.n_beyond_tolerance == 1  # t = 50 s: nearest fusion prediction is 29 s away
    assert fusion.matches.coverage == pytest.approx(3 / 4)
    assert fusion.scores.n == 3
    assert fusion.scores.accuracy == pytest.approx(2 / 3)


def test_merge_sums_probabilities_into_the_target_and_relabels_annotations():
    est = evaluate_methods(_dataset(), merge={"sad": "stressed"})
    assert "sad" not in est.labels
    assert _confusion(est, "fusion")[("stressed", "stressed")] == 1  # p_stressed + p_sad = 0.6 > p_focused


def test_choices_restrict_a_baseline_to_the_states_it_can_predict():
    free = evaluate_methods(_dataset())
    assert _confusion(free, "qwen") == {("sad", "happy"): 1, ("focused", "focused"): 1}
    est = evaluate_methods(_dataset(), merge={"sad": "stressed"}, choices={"qwen": ("neutral", "fatigued", "stressed")})
    assert _confusion(est, "qwen") == {("stressed", "neutral"): 1, ("focused", "stressed"): 1}
    qwen = est.methods["qwen"]
    assert qwen.choices == ("neutral", "fatigued", "stressed")
    assert qwen.matches.n_without_predictions == 1  # group A's trial has no qwen prediction
    assert est.methods["fusion"].choices is None


def test_groups_restrict_the_evaluated_annotations():
    est = evaluate_methods(_dataset(), groups=["C"])
    assert est.n_annotations == 3
    assert est.methods["fusion"].matches.coverage == pytest.approx(2 / 3)


def test_tolerance_widens_the_match():
    assert evaluate_methods(_dataset(), tolerance_s=30.0).methods["fusion"].matches.coverage == 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"merge": {"sad": "angry"}}, "'angry' is not one of neutral"),
        ({"merge": {"sad": "sad"}}, "cannot be merged into itself"),
        ({"merge": {"sad": "stressed", "stressed": "fatigued"}}, "'stressed' is itself merged into 'fatigued'"),
        ({"choices": {"gpt": ("neutral",)}}, "method 'gpt'; predictions.csv has fusion, qwen"),
        ({"merge": {"sad": "stressed"}, "choices": {"qwen": ("sad",)}}, "'sad' is merged into 'stressed'"),
        ({"choices": {"qwen": ("neutral", "neutral")}}, "named twice"),
        ({"groups": ["D"]}, "--group 'D' is not one of A, B, C"),
        ({"tolerance_s": -1.0}, "tolerance must be ≥ 0 s"),
    ],
)
def test_bad_options_are_refused_with_a_reason(kwargs, message):
    with pytest.raises(ValueError, match=message):
        evaluate_methods(_dataset(), **kwargs)


def test_option_parsing():
    assert parse_merge(["sad=stressed"]) == {"sad": "stressed"}
    assert parse_choices(["qwen=neutral, fatigued,stressed"]) == {"qwen": ("neutral", "fatigued", "stressed")}
    with pytest.raises(ValueError, match="expected SOURCE=TARGET"):
        parse_merge(["sad"])
    with pytest.raises(ValueError, match="expected METHOD=state1"):
        parse_choices(["qwen="])


def test_estimation_json_names_scores_coverage_confusion_and_labels():
    doc = estimation_json(evaluate_methods(_dataset(), merge={"sad": "stressed"}))
    fusion = doc["methods"]["fusion"]
    assert doc["labels"] == ["neutral", "focused", "happy", "fatigued", "frustrated", "stressed"]
    assert fusion["accuracy"] == pytest.approx(1.0)
    assert fusion["coverage"] == pytest.approx(0.75)
    assert (fusion["n_matched"], fusion["n_unmatched"], fusion["n_beyond_tolerance"]) == (3, 1, 1)
    assert len(fusion["confusion"]) == 6 and sum(map(sum, fusion["confusion"])) == 3
    assert fusion["support"]["stressed"] == 1 and fusion["recall"]["happy"] is None
    assert set(fusion) >= {"weighted_f1", "macro_f1", "balanced_accuracy", "weighted_recall"}
