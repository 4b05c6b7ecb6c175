"""Simulated HLK-LD6002 reports: refresh, ranges, noise, dropouts, silence, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from sim.signals.radar import RadarSynth

NS = 1_000_000_000


def collect(synth: RadarSynth, seconds: int, breath: float = 15.0, heart: float = 72.0, start: int = 0, **kwargs):
    out = []
    for s in range(start + 1, start + seconds + 1):
        out += synth.step(s * NS, breath, heart, **kwargs)
    return out


def of(readings, kind: str) -> list:
    return [r for r in readings if r.kind == kind]


def test_each_report_type_refreshes_about_once_a_second_in_time_order():
    readings = collect(RadarSynth(np.random.default_rng(1)), 60)
    for kind in ("breath", "heart", "distance", "presence"):
        t = np.array([r.t_ns for r in of(readings, kind)])
        assert len(t) == pytest.approx(60, abs=2)
        assert np.median(np.diff(t)) == pytest.approx(NS, rel=0.05)
    times = [r.t_ns for r in readings]
    assert times == sorted(times)


def test_rates_track_the_truth_within_noise_and_dropouts_read_zero():
    readings = collect(RadarSynth(np.random.default_rng(2), dropout_prob=0.1), 120)
    breath = np.array([r.value for r in of(readings, "breath")])
    heart = np.array([r.value for r in of(readings, "heart")])
    assert 0.03 < np.mean(breath == 0.0) < 0.2
    assert np.mean(breath[breath > 0]) == pytest.approx(15.0, abs=0.5)
    assert np.std(breath[breath > 0]) == pytest.approx(0.5, abs=0.2)
    assert np.mean(heart[heart > 0]) == pytest.approx(72.0, abs=1.0)


def test_the_estimate_lags_a_change_in_breath_rate():
    synth = RadarSynth(np.random.default_rng(3), breath_noise_bpm=0.0, dropout_prob=0.0)
    collect(synth, 20, breath=12.0)
    after = [r.value for r in of(collect(synth, 20, breath=24.0, start=20), "breath")]
    assert 12.0 < after[0] < 18.0 and after[-1] == pytest.approx(24.0, abs=0.2)


def test_out_of_range_rates_read_zero():
    readings = collect(RadarSynth(np.random.default_rng(4), dropout_prob=0.0), 20, breath=60.0, heart=45.0)
    assert all(r.value == 0.0 for r in of(readings, "breath") + of(readings, "heart"))


def test_target_out_of_range_or_absent_gives_no_vitals_and_invalid_distance():
    for kwargs in ({"distance_m": 2.0}, {"present": False}):
        readings = collect(RadarSynth(np.random.default_rng(5), dropout_prob=0.0), 10, **kwargs)
        assert all(r.value == 0.0 for r in of(readings, "breath") + of(readings, "heart"))
        assert all(not r.valid and r.value == 0.0 for r in of(readings, "distance"))
    absent = collect(RadarSynth(np.random.default_rng(5)), 5, present=False)
    assert all(r.value == 0.0 for r in of(absent, "presence"))


def test_distance_is_reported_in_cm():
    readings = collect(RadarSynth(np.random.default_rng(6)), 10, distance_m=0.9)
    cm = np.array([r.value for r in of(readings, "distance")])
    assert np.all([r.valid for r in of(readings, "distance")])
    assert np.mean(cm) == pytest.approx(90.0, abs=1.5)


def test_silent_fault_sends_nothing_and_reports_resume_after():
    synth = RadarSynth(np.random.default_rng(7))
    assert collect(synth, 10, fault="silent") == []
    assert len(synth.step(12 * NS, 15.0, 72.0)) >= 4


def test_same_seed_gives_identical_reports():
    a = collect(RadarSynth(np.random.default_rng(8)), 30)
    b = collect(RadarSynth(np.random.default_rng(8)), 30)
    assert a == b


def test_unknown_fault_is_refused():
    with pytest.raises(ValueError, match="unknown radar fault"):
        RadarSynth(np.random.default_rng(0)).step(NS, 15.0, 72.0, fault="jam")
