"""HRV conventions (NeuroKit) and RR screening."""

from __future__ import annotations

import neurokit2 as nk
import numpy as np
import pytest

from services.estimator.hrv import ACCEPTED, RRTracker, hrv_time

NS = 1_000_000_000
MS = 1_000_000


def track(rr_ms: list[float], window_s: float = 60.0) -> tuple[RRTracker, int]:
    """Feed beats separated by the given RR; each beat is known 0.4 s after its peak."""
    tracker = RRTracker(window_s)
    t = NS
    tracker.add_beat(t, t + 400 * MS)
    for rr in rr_ms:
        t += int(rr * MS)
        tracker.add_beat(t, t + 400 * MS)
    return tracker, t + 400 * MS


def test_time_domain_hrv_follows_neurokit_conventions():
    rr = np.array([812, 845, 790, 870, 905, 860, 820, 801, 835, 880, 910, 850], dtype=float)
    ok = np.full(len(rr), ACCEPTED)
    stats = hrv_time(rr, ok, np.r_[False, np.ones(len(rr) - 1, bool)])
    peaks_ms = np.concatenate(([0], np.cumsum(rr))).astype(int)
    ref = nk.hrv_time(peaks_ms, sampling_rate=1000)
    assert stats.hr_mean_bpm == pytest.approx(60_000 / ref["HRV_MeanNN"].iloc[0])
    assert stats.rmssd_ms == pytest.approx(ref["HRV_RMSSD"].iloc[0])
    assert stats.sdnn_ms == pytest.approx(ref["HRV_SDNN"].iloc[0])
    assert stats.pnn50 == pytest.approx(ref["HRV_pNN50"].iloc[0])
    assert stats.rr_outlier_frac == 0.0


def test_rr_far_from_recent_median_is_an_outlier_and_left_out():
    steady = [800.0, 810.0, 790.0, 805.0, 795.0]
    tracker, now = track([*steady, 1100.0, 800.0, 805.0])
    stats = tracker.stats(now, 60.0)
    assert stats.rr_outlier_frac == pytest.approx(1 / 8)
    assert stats.hr_mean_bpm == pytest.approx(60_000 / np.mean([*steady, 800.0, 805.0]))


def test_successive_differences_do_not_bridge_a_rejected_rr():
    # 1200 is rejected; the 900 after it is accepted (12.5 % from the median 800) but has no accepted predecessor.
    tracker, now = track([800.0, 800.0, 800.0, 800.0, 1200.0, 900.0, 900.0])
    stats = tracker.stats(now, 60.0)
    assert stats.rr_outlier_frac == pytest.approx(1 / 7)
    assert stats.rmssd_ms == pytest.approx(0.0)


def test_implausible_rr_is_rejected():
    tracker, now = track([800.0, 800.0, 250.0, 800.0, 2500.0, 800.0])
    assert tracker.stats(now, 60.0).rr_outlier_frac == pytest.approx(2 / 6)


def test_a_sustained_heart_rate_change_is_adopted_after_a_few_beats():
    tracker, now = track([1000.0] * 9 + [700.0] * 20, window_s=60.0)
    # The median of the last 9 plausible RR is 700 ms once five short intervals are among them.
    assert tracker.stats(now, 60.0).rr_outlier_frac == pytest.approx(5 / 29)
    recent = tracker.stats(now, 8.0)
    assert recent.rr_outlier_frac == 0.0
    assert recent.hr_mean_bpm == pytest.approx(60_000 / 700.0)


def test_too_few_intervals_give_nan_for_the_caller_to_mask():
    tracker, now = track([800.0, 810.0])  # two RR: no reference to screen them yet, so none is known
    stats = tracker.stats(now, 60.0)
    assert np.isnan(stats.hr_mean_bpm) and np.isnan(stats.rmssd_ms) and np.isnan(stats.rr_outlier_frac)
    tracker, now = track([800.0, 810.0, 790.0])
    stats = tracker.stats(now, 60.0)
    assert stats.hr_mean_bpm == pytest.approx(60_000 / 800.0) and stats.rr_outlier_frac == 0.0


def test_a_missed_beat_at_the_start_of_a_chain_is_screened_as_later_in_it():
    rr = [1600.0, *[800.0 + 5 * (i % 3) for i in range(10)]]  # the first beat after the start went undetected
    tracker, now = track(rr)
    stats = tracker.stats(now, 60.0)
    assert stats.rr_outlier_frac == pytest.approx(1 / 11)
    assert stats.sdnn_ms < 10.0 and stats.hr_mean_bpm == pytest.approx(60_000 / np.mean(rr[1:]))


def test_a_gap_keeps_the_reference_so_a_missed_beat_right_after_it_is_an_outlier():
    tracker, now = track([800.0] * 10)
    tracker.reset()  # a gap in the PPG: a new chain of beats
    t = now + 5 * NS
    for rr in (0.0, 1600.0, 800.0, 810.0, 790.0):
        t += int(rr * MS)
        tracker.add_beat(t, t + 400 * MS)
    stats = tracker.stats(t + 400 * MS, 60.0)
    assert stats.rr_outlier_frac == pytest.approx(1 / 14)


def test_only_intervals_inside_the_window_and_known_by_t_count():
    rr = [900.0 + 10.0 * i for i in range(20)]
    tracker, _ = track(rr, window_s=10.0)
    beats = NS + np.concatenate(([0], np.cumsum(rr))) * MS
    for t in (beats[-1] + 200 * MS, beats[-1] + 400 * MS, beats[-1] + 3 * NS):
        known = beats[beats + 400 * MS <= t]
        inside = np.diff(known)[known[:-1] > t - 10 * NS] / MS
        assert tracker.stats(int(t), 10.0).hr_mean_bpm == pytest.approx(60_000 / inside.mean())
