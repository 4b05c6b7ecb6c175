"""Survey descriptives on hand values: SD with ddof = 1, IQR by linear interpolation, composite dominance."""

from __future__ import annotations

import math

import pytest

from services.study.surveys import ALL_TASKS, describe, survey_results, surveys_json
from tests.study.builders import study


def test_describe_uses_sample_sd_and_linearly_interpolated_quartiles():
    d = describe([8, 1, 4, 3])  # sorted 1, 3, 4, 8
    assert d.n == 4 and d.mean == 4.0 and d.median == 3.5
    assert d.sd == pytest.approx(math.sqrt(26 / 3))  # Σ(x − 4)² = 26, over n − 1 = 3
    assert d.q1 == pytest.approx(2.5)  # position 0.75: 1 + 0.75·(3 − 1)
    assert d.q3 == pytest.approx(5.0)  # position 2.25: 4 + 0.25·(8 − 4)
    assert d.iqr == pytest.approx(2.5)


def test_describe_six_values():
    d = describe([2, 4, 4, 5, 7, 9])
    assert d.mean == pytest.approx(31 / 6)
    assert d.sd == pytest.approx(math.sqrt(37 / 6))
    assert (d.median, d.q1, d.q3, d.iqr) == pytest.approx((4.5, 4.0, 6.5, 2.5))


def test_a_single_score_has_no_sd():
    d = describe([7])
    assert math.isnan(d.sd) and d.iqr == 0.0 and d.median == 7.0


def _trials(*people):
    return [(p, g, t, 1, 100.0) for p, g in people for t in (1, 2)]


def test_descriptives_are_split_by_group_task_and_item_and_pooled_over_tasks():
    people = [("P1", "A"), ("P2", "A"), ("P3", "B")]
    scores = [
        ("P1", "A", 1, "mental_workload", 4),
        ("P2", "A", 1, "mental_workload", 6),
        ("P1", "A", 2, "mental_workload", 8),
        ("P2", "A", 2, "mental_workload", 7),
        ("P3", "B", 1, "mental_workload", 10),
        ("P1", "A", 1, "satisfaction", 3),
    ]
    sr = survey_results(study(_trials(*people), surveys=scores).surveys)
    assert sr.cells[("A", 1, "mental_workload")].mean == 5.0
    assert sr.cells[("A", 1, "mental_workload")].sd == pytest.approx(math.sqrt(2))
    assert sr.cells[("A", 2, "mental_workload")].median == 7.5
    assert sr.cells[("A", ALL_TASKS, "mental_workload")].mean == pytest.approx(6.25)
    assert sr.cells[("B", 1, "mental_workload")].n == 1
    assert ("B", 2, "mental_workload") not in sr.cells
    assert sr.items == ("mental_workload", "satisfaction")
    doc = surveys_json(sr)
    assert doc["groups"]["A"]["1"]["mental_workload"]["mean"] == 5.0
    assert doc["groups"]["B"]["1"]["mental_workload"]["sd"] is None  # one score: no SD, null in JSON


def _control(p, g, task, mastery, control, steering):
    return [
        (p, g, task, "task_mastery", mastery),
        (p, g, task, "overall_control", control),
        (p, g, task, "steering_responsiveness", steering),
    ]


def test_composite_dominance_is_the_mean_of_the_three_control_items():
    scores = _control("P1", "C", 1, 8, 7, 6) + _control("P2", "C", 1, 9, 8, 7) + _control("P1", "C", 2, 10, 10, 10)
    sr = survey_results(study(_trials(("P1", "C"), ("P2", "C")), surveys=scores).surveys)
    assert sr.composite[("C", 1)].mean == pytest.approx(7.5)  # = mean of item means 8.5, 7.5, 6.5
    assert sr.composite[("C", 1)].n == 2
    assert sr.composite[("C", ALL_TASKS)].mean == pytest.approx((7 + 8 + 10) / 3)
    assert sr.composite_missing == () and sr.n_incomplete == 0


def test_the_papers_composite_from_its_item_means():
    # task mastery 8.40, overall control 7.40, steering 6.60 → composite 7.47 (group C)
    scores = _control("P1", "C", 1, 8.4, 7.4, 6.6)
    sr = survey_results(study(_trials(("P1", "C")), surveys=scores).surveys)
    assert round(sr.composite[("C", 1)].mean, 2) == 7.47


def test_an_incomplete_control_answer_enters_no_composite_and_is_counted():
    scores = _control("P1", "A", 1, 6, 6, 6) + _control("P2", "A", 1, 2, 2, 2)[:2]
    sr = survey_results(study(_trials(("P1", "A"), ("P2", "A")), surveys=scores).surveys)
    assert sr.composite[("A", 1)].n == 1 and sr.composite[("A", 1)].mean == 6.0
    assert sr.n_incomplete == 1


def test_without_control_items_the_composite_names_what_is_missing():
    sr = survey_results(study(_trials(("P1", "A")), surveys=[("P1", "A", 1, "satisfaction", 5)]).surveys)
    assert sr.composite == {}
    assert sr.composite_missing == ("task_mastery", "overall_control", "steering_responsiveness")
