"""State proportions over normalized task progress, checked on datasets worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.study.proportions import (
    BINS,
    progress_bin,
    progress_percent,
    proportions_json,
    relative_change,
    state_proportions,
    summary,
)
from tests.study.builders import study

A1 = ("P1", "A", 1, 1)
A2 = ("P1", "A", 1, 2)


def _cells(sp):
    """{(trial row, bin): (neutral, productive, adverse)} in percent."""
    c = sp.cells
    return {(int(t), int(b)): tuple(np.round(s, 6)) for t, b, s in zip(c.trial, c.bin, c.share, strict=True)}


def test_bin_edges_follow_the_paper_formula():
    duration = np.full(9, 100.0)
    t = np.array([5.0, 4.999999, 0.0, 100.0, 250.0, -3.0, 95.0, 94.9, 99.99])
    assert progress_bin(progress_percent(t, duration)).tolist() == [5, 0, 0, 95, 95, 0, 95, 90, 95]
    assert progress_percent(np.array([250.0, -3.0]), np.array([100.0, 100.0])).tolist() == [100.0, 0.0]


def test_progress_is_normalized_by_each_trials_duration():
    # 7.5 s of a 150 s trial is P = 5 exactly: bin 5, not 0
    assert progress_bin(progress_percent(np.array([7.5, 7.4]), np.array([150.0, 150.0]))).tolist() == [5, 0]


def test_a_decimal_time_on_a_bin_edge_is_in_that_bin_despite_float_rounding():
    # 100·1.15/23 = 4.999999999999999 in floats, 100·9.45/21 = 44.99999999999999: exactly 5 % and 45 %
    t, v = np.array([1.15, 9.45, 18.9, 1.149]), np.array([23.0, 21.0, 21.0, 23.0])
    assert progress_bin(progress_percent(t, v)).tolist() == [5, 45, 90, 0]
    # every t on a 5 % edge of an integer duration, to the hundredth of a second, lands on its edge
    durations = np.arange(20, 601, dtype=float)
    edges = [(k * d / 20, d, 5 * k) for d in durations for k in range(20) if round(k * d / 20, 2) == k * d / 20]
    t, v, b = (np.array(c) for c in zip(*edges, strict=True))
    assert (progress_bin(progress_percent(np.round(t, 2), v)) == np.minimum(b, 95)).all()


def test_cell_shares_are_category_counts_over_the_bins_annotations():
    ds = study(
        [(*A1, 100.0)],
        [
            (*A1, 1.0, "neutral"),
            (*A1, 2.0, "focused"),
            (*A1, 3.0, "happy"),
            (*A1, 4.0, "frustrated"),
            (*A1, 50.0, "sad"),
            (*A1, 100.0, "focused"),  # P = 100 → bin 95
            (*A1, 120.0, "neutral"),  # beyond the duration: clamped to 100 → bin 95
        ],
    )
    sp = state_proportions(ds)
    assert _cells(sp) == {(0, 0): (25.0, 50.0, 25.0), (0, 50): (0.0, 0.0, 100.0), (0, 95): (50.0, 50.0, 0.0)}
    assert sp.cells.n.tolist() == [4, 1, 2]


def _two_trials():
    return study(
        [(*A1, 100.0), (*A2, 200.0)],
        [
            (*A1, 1.0, "neutral"),
            (*A1, 2.0, "focused"),
            (*A1, 3.0, "happy"),
            (*A1, 4.0, "frustrated"),
            (*A1, 50.0, "sad"),
            (*A1, 100.0, "focused"),
            (*A1, 120.0, "neutral"),
            (*A2, 1.0, "focused"),  # bin 0
            (*A2, 190.0, "stressed"),  # P = 95 → bin 95
        ],
    )


def test_group_curve_averages_only_the_trials_with_annotations_in_the_bin():
    sp = state_proportions(_two_trials())
    (curve,) = sp.curves
    assert (curve.group, curve.task) == ("A", 1)
    np.testing.assert_allclose(curve.share[0], [12.5, 75.0, 12.5])  # mean of (25, 50, 25) and (0, 100, 0)
    np.testing.assert_allclose(curve.share[10], [0.0, 0.0, 100.0])  # bin 50: trial 2 is empty there, not zero
    np.testing.assert_allclose(curve.share[19], [25.0, 25.0, 50.0])  # mean of (50, 50, 0) and (0, 0, 100)
    assert curve.n_trials[[0, 10, 19]].tolist() == [2, 1, 2]
    assert np.isnan(curve.share[1]).all() and curve.n_trials[1] == 0


def test_group_total_is_the_mean_over_non_empty_cells():
    total = state_proportions(_two_trials()).totals["A"]
    # cells (25,50,25), (0,0,100), (50,50,0), (0,100,0), (0,0,100)
    np.testing.assert_allclose(total.share, [15.0, 40.0, 45.0])
    assert (total.n_cells, total.n_trials, total.n_annotations) == (5, 2, 9)


def test_a_trial_with_one_annotation_is_one_full_cell():
    sp = state_proportions(study([(*A1, 80.0)], [(*A1, 40.0, "fatigued")]))
    assert _cells(sp) == {(0, 50): (0.0, 0.0, 100.0)}
    np.testing.assert_allclose(sp.totals["A"].share, [0.0, 0.0, 100.0])


def test_an_annotation_before_the_trial_start_counts_in_the_first_bin():
    sp = state_proportions(study([(*A1, 80.0)], [(*A1, -0.4, "neutral"), (*A1, 2.0, "focused")]))
    assert _cells(sp) == {(0, 0): (50.0, 50.0, 0.0)}


def test_a_group_whose_trials_have_no_annotations_is_named_and_a_zero_reference_is_not_a_number():
    trials = [(*A1, 80.0), ("P2", "B", 1, 1, 80.0), ("P3", "C", 1, 1, 80.0)]
    sp = state_proportions(study(trials, [(*A1, 10.0, "focused"), ("P2", "B", 1, 1, 10.0, "sad")]))
    assert sp.unannotated_groups == ["C"]
    assert proportions_json(sp)["groups_without_annotations"] == ["C"] and "C" not in proportions_json(sp)["groups"]
    text = summary(sp)
    assert "no annotations in the trials of group(s) C" in text
    assert "A vs B n/a (reference 0 %)" in text and "B vs A -100.0 %" in text and "nan" not in text


def test_relative_productive_change_reproduces_the_papers_figure():
    assert round(relative_change(79.2, 56.7), 1) == 39.7
    assert math.isnan(relative_change(10.0, 0.0))


def _groups_a_and_c():
    a, c = ("P1", "A", 1, 1), ("P2", "C", 1, 1)
    return study(
        [(*a, 100.0), (*c, 100.0)],
        [
            (*a, 1.0, "focused"),
            (*a, 2.0, "neutral"),
            (*c, 1.0, "focused"),
            (*c, 2.0, "focused"),
            (*c, 3.0, "happy"),
            (*c, 4.0, "sad"),
        ],
    )


def test_relative_productive_compares_every_pair_of_group_totals():
    sp = state_proportions(_groups_a_and_c())
    assert sp.relative_productive[("C", "A")] == pytest.approx(50.0)  # (75 / 50 − 1)·100
    assert sp.relative_productive[("A", "C")] == pytest.approx(-100.0 / 3)


def test_proportions_json_names_totals_curves_and_relative_changes():
    doc = proportions_json(state_proportions(_groups_a_and_c()))
    assert doc["groups"]["C"]["total"] == {"neutral": 0.0, "productive": 75.0, "adverse": 25.0}
    assert doc["groups"]["A"]["curves"]["1"]["0"] == {"neutral": 50.0, "productive": 50.0, "adverse": 0.0}
    assert list(doc["groups"]["A"]["curves"]["1"]) == ["0"]  # empty bins are left out
    assert doc["relative_productive"]["C_vs_A"] == pytest.approx(50.0)
    assert doc["bins"] == list(BINS)
    assert doc["performance"]["A"]["1"] == {"n_trials": 1, "mean_completion": 1.0, "mean_duration_s": 100.0}
