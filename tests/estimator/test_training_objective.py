"""Balancing weights ω_t and the loss (eq. pilot-loss), modality dropout, and the evaluation metrics."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import accuracy_score, balanced_accuracy_score, confusion_matrix, f1_score

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES, CATEGORY_OF
from services.estimator.training.metrics import classification_metrics
from services.estimator.training.objective import STATE_TO_CATEGORY, balance_weights, modality_dropout, pilot_loss


def total_by(weights: np.ndarray, keys: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for w, k in zip(weights, keys, strict=True):
        out[k] = out.get(k, 0.0) + w
    return out


def test_a_participant_with_ten_times_more_windows_gets_the_same_total_weight() -> None:
    participant = ["small"] * 12 + ["large"] * 120
    trial = ["t1"] * 132
    episode = ["e1", "e2", "e3"] * 4 + ["e1", "e2", "e3"] * 40
    w = balance_weights(np.array(participant), np.array(trial), np.array(episode))
    totals = total_by(w, participant)
    assert totals["small"] == pytest.approx(totals["large"])
    assert w.mean() == pytest.approx(1.0)


def test_trials_and_episodes_split_their_parent_weight_equally() -> None:
    # one participant: trial A has one 30-window episode; trial B has a 2-window and a 10-window episode
    trial = ["A"] * 30 + ["B"] * 12
    episode = ["a1"] * 30 + ["b1"] * 2 + ["b2"] * 10
    participant = ["p"] * 42
    w = balance_weights(np.array(participant), np.array(trial), np.array(episode))
    by_trial, by_episode = total_by(w, trial), total_by(w, [t + e for t, e in zip(trial, episode, strict=True)])
    assert by_trial["A"] == pytest.approx(by_trial["B"])
    assert by_episode["Bb1"] == pytest.approx(by_episode["Bb2"]) == pytest.approx(by_trial["A"] / 2)


def test_episode_ids_are_scoped_to_their_trial_and_participant() -> None:
    # the same episode name in two participants must not be pooled into one episode
    w = balance_weights(np.array(["p", "p", "q"]), np.array(["t", "t", "t"]), np.array(["e", "e", "e"]))
    assert w.tolist() == pytest.approx([0.75, 0.75, 1.5])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.booleans(), min_size=3, max_size=3), min_size=1, max_size=64), st.integers(0, 2**31))
def test_modality_dropout_drops_at_most_one_observed_token_and_never_the_only_one(rows, seed) -> None:
    available = torch.tensor(rows, dtype=torch.bool)
    kept = modality_dropout(available, p=0.7, generator=torch.Generator().manual_seed(seed))
    dropped = available & ~kept
    assert not torch.any(kept & ~available)  # nothing absent becomes available
    assert torch.all(dropped.sum(1) <= 1)
    assert torch.all(kept.sum(1) >= torch.clamp(available.sum(1), max=1))  # a lone token always survives


def test_modality_dropout_with_p_one_drops_exactly_one_of_several_and_each_token_sometimes() -> None:
    available = torch.ones(3000, 3, dtype=torch.bool)
    kept = modality_dropout(available, p=1.0, generator=torch.Generator().manual_seed(0))
    assert torch.all(kept.sum(1) == 2)
    share = (~kept).float().mean(0)
    assert torch.all((share > 0.28) & (share < 0.39))
    none_dropped = modality_dropout(available, p=0.0, generator=torch.Generator().manual_seed(0))
    assert torch.equal(none_dropped, available)


def test_category_target_is_the_category_of_the_state() -> None:
    for i, state in enumerate(AFFECT_STATES):
        assert AFFECT_CATEGORIES[STATE_TO_CATEGORY[i]] == CATEGORY_OF[state]


def test_pilot_loss_weighs_each_window_by_omega_and_gamma_scales_the_state_term() -> None:
    g = torch.Generator().manual_seed(0)
    logits_p, logits_r = torch.randn(4, 7, generator=g), torch.randn(4, 3, generator=g)
    state = torch.tensor([0, 3, 1, 6])
    weight = torch.tensor([2.0, 0.0, 1.0, 1.0])
    ce_p = torch.nn.functional.cross_entropy(logits_p, state, reduction="none")
    ce_r = torch.nn.functional.cross_entropy(logits_r, STATE_TO_CATEGORY[state], reduction="none")
    expected = (weight * (ce_r + 0.5 * ce_p)).mean()
    torch.testing.assert_close(pilot_loss(logits_p, logits_r, state, weight, gamma=0.5), expected)


@pytest.mark.filterwarnings("ignore::UserWarning")  # sklearn's single-label and unseen-prediction notes
@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=200))
def test_metrics_match_sklearn(pairs) -> None:
    y_true, y_pred = np.array(pairs).T
    labels = list(range(7))
    m = classification_metrics(y_true, y_pred, AFFECT_STATES)
    for average in ("weighted", "macro"):
        oracle = f1_score(y_true, y_pred, labels=labels, average=average, zero_division=0)
        assert m[f"{average}_f1"] == pytest.approx(oracle)
    assert m["accuracy"] == pytest.approx(accuracy_score(y_true, y_pred))
    assert m["balanced_accuracy"] == pytest.approx(balanced_accuracy_score(y_true, y_pred))
    assert np.array_equal(m["confusion"], confusion_matrix(y_true, y_pred, labels=labels))
