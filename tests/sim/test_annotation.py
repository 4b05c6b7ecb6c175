"""Self-annotation: flagged moments (shifts, errors, assistance, check-ins) and noisy reports at them."""

from __future__ import annotations

import dataclasses
from dataclasses import astuple

import numpy as np
import pytest
from msgspec.structs import replace

from common.labels import AFFECT_STATES, CATEGORY_OF
from sim.annotation import ANNOTATION_COLUMNS, Flag, annotate, confusion_weights, flag_moments
from sim.operator.affect import StateTimeline
from sim.operator.config import load_operator_config
from sim.operator.traits import OperatorTraits

CONFIG = load_operator_config()
ANN = CONFIG.annotation
OPERATOR = OperatorTraits("P07", 70.0, 1.0, 14.0, 0.01, 1.0, 1.0, 1.0, 1.0, 0.0)


def timeline() -> StateTimeline:
    tl = StateTimeline(0.0, "neutral")
    for t, s in ((12.0, "focused"), (40.0, "stressed"), (46.0, "focused"), (80.0, "neutral")):
        tl.append(t, s)
    return tl


def test_flags_mark_each_shift_error_assist_and_check_in_in_time_order():
    flags = flag_moments(
        timeline(), 90.0, np.random.default_rng(0), ANN, errors_s=[30.0], assist_starts_s=[60.0], assist_ends_s=[66.0]
    )
    times = [f.t_s for f in flags]
    assert times == sorted(times) and all(0 <= t <= 90.0 for t in times)
    reasons = [f.reason for f in flags]
    assert reasons.count("shift") == 4
    assert {"error", "assist_start", "assist_end"} <= set(reasons)
    lo, hi = ANN.shift_lag_s
    for shift_t in (12.0, 40.0, 46.0, 80.0):
        assert any(f.reason == "shift" and lo <= f.t_s - shift_t <= hi for f in flags)
    stretch = 90.0 / ANN.checkins_per_trial  # each holds a check-in, or the flag it merged into just before
    for k in range(ANN.checkins_per_trial):
        assert any(k * stretch - ANN.merge_s <= t < (k + 1) * stretch for t in times)


def test_every_progress_bin_gets_an_annotation_from_the_check_ins():
    flags = flag_moments(StateTimeline(0.0, "focused"), 137.0, np.random.default_rng(1), ANN)
    bins = {int(100 * f.t_s / 137.0 // 5) for f in flags}
    assert bins == set(range(20))


def test_close_moments_merge_into_one_flag_keeping_the_weightier_reason():
    tl = StateTimeline(0.0, "focused")
    tl.append(29.9, "frustrated")
    no_checkins = replace(ANN, checkins_per_trial=0)
    flags = flag_moments(tl, 60.0, np.random.default_rng(2), no_checkins, errors_s=[30.0])
    assert [f.reason for f in flags] == ["error"]


def test_one_row_per_flag_with_ids_and_valid_lower_case_states():
    flags = flag_moments(timeline(), 90.0, np.random.default_rng(3), ANN, errors_s=[30.0])
    rows = annotate(flags, timeline(), OPERATOR, np.random.default_rng(4), ANN, group="A", task=2, trial=3)
    assert len(rows) == len(flags)
    assert all(r.state in AFFECT_STATES for r in rows)
    assert {(r.participant, r.group, r.task, r.trial) for r in rows} == {("P07", "A", 2, 3)}
    assert [r.t_s for r in rows] == [round(f.t_s, 3) for f in flags]
    assert len(astuple(rows[0])) == len(ANNOTATION_COLUMNS) == 6


def test_a_noiseless_operator_reports_the_latent_state():
    flags = [Flag(t, "checkin") for t in np.linspace(0.5, 89.5, 60)]
    rows = annotate(flags, timeline(), OPERATOR, np.random.default_rng(5), ANN, group="A", task=1, trial=1)
    assert [r.state for r in rows] == [timeline().at(f.t_s) for f in flags]


@pytest.mark.parametrize("noise", [0.1, 0.3])
def test_report_noise_rate_is_respected(noise):
    n = 4000
    flags = [Flag(float(t), "checkin") for t in np.linspace(0.0, 90.0, n)]
    noisy = dataclasses.replace(OPERATOR, annotation_noise=noise)
    rows = annotate(flags, timeline(), noisy, np.random.default_rng(6), ANN, group="A", task=1, trial=1)
    wrong = np.mean([r.state != timeline().at(f.t_s) for r, f in zip(rows, flags, strict=True)])
    assert wrong == pytest.approx(noise, abs=3 * np.sqrt(noise * (1 - noise) / n))


def test_mistaken_reports_stay_in_the_same_category_more_often_than_not():
    tl = StateTimeline(0.0, "frustrated")
    flags = [Flag(float(t), "checkin") for t in np.linspace(0.0, 60.0, 3000)]
    noisy = dataclasses.replace(OPERATOR, annotation_noise=1.0)
    rows = annotate(flags, tl, noisy, np.random.default_rng(7), ANN, group="A", task=1, trial=1)
    assert all(r.state != "frustrated" for r in rows)
    same = np.mean([CATEGORY_OF[r.state] == "adverse" for r in rows])
    assert same > 0.6


def test_confusion_weights_prefer_category_then_listed_neighbours():
    w = confusion_weights(ANN)
    idx = AFFECT_STATES.index
    assert np.all(np.diag(w) == 0)
    assert w[idx("stressed"), idx("frustrated")] == ANN.same_category
    assert w[idx("neutral"), idx("focused")] == ANN.adjacent > w[idx("neutral"), idx("sad")] == ANN.other


def test_flags_are_deterministic_for_a_seed_and_refuse_an_empty_trial():
    a = flag_moments(timeline(), 90.0, np.random.default_rng(8), ANN)
    assert a == flag_moments(timeline(), 90.0, np.random.default_rng(8), ANN)
    with pytest.raises(ValueError, match="duration"):
        flag_moments(timeline(), 0.0, np.random.default_rng(8), ANN)
