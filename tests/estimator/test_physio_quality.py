"""PhysioExtractor under faults, bad timestamps and missing radar: masks and quality descriptors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.estimator.physio import PhysioExtractor
from sim.signals.ppg import PpgSynth

NS = 1_000_000_000
STEP_NS = 100_000_000


def simulate(fs: float, seconds: float, fault_from_s: float = np.inf, seed: int = 1, **fault) -> PhysioExtractor:
    """Stream simulated PPG in 100 ms batches; from `fault_from_s` on, step with the given keyword arguments."""
    synth = PpgSynth(fs, np.random.default_rng(seed))
    ex = PhysioExtractor(fs)
    for k in range(1, int(seconds * 10) + 1):
        kwargs = fault if k / 10 > fault_from_s else {}
        ex.push_ppg(*synth.step(k * STEP_NS, 72.0, 1.0, **kwargs))
    return ex


def at_end(ex: PhysioExtractor, seconds: float) -> dict:
    return ex.features(int(seconds * NS)).as_dict()


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_clean_ppg_has_full_coverage_and_low_fault_descriptors(fs):
    f = at_end(simulate(fs, 30), 30)
    assert f["coverage"] == pytest.approx(1.0, abs=0.01)
    assert f["flatline"] < 0.15 and f["clipping"] < 0.05 and f["rr_outlier_frac"] == 0.0
    assert f["hr_mean_bpm"] == pytest.approx(72, abs=4)
    assert 0.3 < f["ppg_perfusion_pct"] < 3.0


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_flatline_raises_flatline_and_masks_beats_and_shape(fs):
    f = at_end(simulate(fs, 30, fault_from_s=15, fault="flatline"), 30)
    assert f["flatline"] > 0.95
    for name in ("hr_mean_bpm", "rmssd_ms", "sdnn_ms", "pnn50", "rr_outlier_frac", "ppg_skew", "ppg_kurtosis"):
        assert f[name] is None, name
    assert f["coverage"] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_saturation_raises_clipping(fs):
    f = at_end(simulate(fs, 30, fault_from_s=15, fault="clipping"), 30)
    assert f["clipping"] > 0.3


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_dropout_lowers_coverage_and_no_rr_spans_the_gap(fs):
    synth = PpgSynth(fs, np.random.default_rng(3))
    ex = PhysioExtractor(fs)
    for k in range(1, 301):
        ex.push_ppg(*synth.step(k * STEP_NS, 72.0, 1.0, fault="dropout" if 220 < k <= 250 else None))
    f = at_end(ex, 30)
    assert f["coverage"] == pytest.approx(0.7, abs=0.03)
    assert ex.counts.ppg_gaps == 1
    # The 3 s gap would make an implausible RR if the beat chain were not restarted.
    assert f["rr_outlier_frac"] == 0.0
    assert f["hr_mean_bpm"] == pytest.approx(72, abs=4)


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_motion_artefacts_raise_rr_outliers(fs):
    clean = at_end(simulate(fs, 30), 30)
    moving = at_end(simulate(fs, 30, fault_from_s=18, motion=1.0), 30)
    assert clean["rr_outlier_frac"] == 0.0
    assert moving["rr_outlier_frac"] > 0.3


def test_without_radar_respiration_is_masked():
    f = at_end(simulate(55.0, 12), 12)
    assert f["resp_rate_mean_bpm"] is None and f["resp_rate_std_bpm"] is None
    assert f["resp_coverage"] == 0.0


def test_radar_readings_give_mean_std_and_coverage_over_the_window():
    ex = PhysioExtractor(55.0)
    readings = [14.0, 15.0, 0.0, 16.0, float("nan"), 17.0, 60.0, 15.5, 14.5, 16.5, 15.0, 15.0]
    for i, bpm in enumerate(readings):
        ex.push_resp((i + 1) * NS, bpm)
    f = at_end(ex, 12)
    # Window (2 s, 12 s]: readings at 3…12 s, less the 0, NaN and out-of-range (60 bpm) ones.
    in_window = [16.0, 17.0, 15.5, 14.5, 16.5, 15.0, 15.0]
    assert f["resp_rate_mean_bpm"] == pytest.approx(np.mean(in_window), abs=1e-4)
    assert f["resp_rate_std_bpm"] == pytest.approx(np.std(in_window, ddof=1), abs=1e-4)
    assert f["resp_coverage"] == pytest.approx(len(in_window) / 10)
    assert ex.counts.resp_no_reading == 2 and ex.counts.resp_out_of_range == 1


def test_radar_going_silent_masks_respiration_once_the_window_empties():
    ex = PhysioExtractor(55.0)
    for i in range(10):
        ex.push_resp((i + 1) * NS, 15.0)
    assert at_end(ex, 10)["resp_rate_mean_bpm"] == pytest.approx(15.0)
    assert at_end(ex, 21)["resp_rate_mean_bpm"] is None


def test_duplicate_and_late_batches_are_dropped_and_counted():
    synth = PpgSynth(55.0, np.random.default_rng(4))
    ex = PhysioExtractor(55.0)
    t, x = synth.step(5 * NS, 70.0)
    assert ex.push_ppg(t, x) == len(t)
    before = ex.features(5 * NS)
    assert ex.push_ppg(t[-20:], x[-20:]) == 0
    assert ex.counts.ppg_late_dropped == 20
    np.testing.assert_array_equal(ex.features(5 * NS).values, before.values)


def test_batch_with_unordered_timestamps_is_refused():
    ex = PhysioExtractor(55.0)
    t = np.array([3, 1, 2], np.int64) * 18_000_000
    assert ex.push_ppg(t, np.zeros((3, 4))) == 0
    assert ex.counts.ppg_batches_refused == 1


def test_clock_jump_back_beyond_a_window_restarts_the_extractor():
    synth = PpgSynth(55.0, np.random.default_rng(5))
    ex = PhysioExtractor(55.0)
    ex.push_ppg(*synth.step(60 * NS, 70.0))
    t, x = PpgSynth(55.0, np.random.default_rng(5)).step(5 * NS, 70.0)
    assert ex.push_ppg(t, x) == len(t)
    assert ex.counts.clock_resets == 1
    assert at_end(ex, 5)["coverage"] == pytest.approx(0.5, abs=0.02)


def test_non_finite_samples_are_dropped_and_counted():
    ex = PhysioExtractor(55.0)
    x = np.ones(10)
    x[3] = np.nan
    assert ex.push_ppg(np.arange(1, 11) * 18_000_000, x) == 9
    assert ex.counts.ppg_nonfinite_dropped == 1


def test_wrong_channel_count_is_refused_with_a_clear_error():
    with pytest.raises(ValueError, match=r"shape \(4, 5\)"):
        PhysioExtractor(55.0).push_ppg(np.arange(4), np.zeros((4, 5)))


def test_too_low_rate_is_refused():
    with pytest.raises(ValueError, match="too low"):
        PhysioExtractor(10.0)


batches = st.lists(
    st.tuples(
        st.integers(1, 40),
        st.sampled_from([0, 0, 0, 1, 30]),  # extra sample periods of gap before the batch
        st.sampled_from(["pulse", "flat", "noise", "nan", "huge"]),
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=40, deadline=None)
@given(batches)
def test_masked_features_are_zero_and_unmasked_ones_finite(plan):
    ex = PhysioExtractor(55.0)
    rng = np.random.default_rng(0)
    k = 0
    for n, gap, kind in plan:
        k += gap
        t = (np.arange(k, k + n) * (NS / 55.0)).astype(np.int64)
        k += n
        x = {
            "pulse": 1e6 + 1e4 * np.sin(2 * np.pi * 1.2 * t / NS),
            "flat": np.full(n, 1e6),
            "noise": rng.normal(0, 1e3, n),
            "nan": np.where(rng.random(n) < 0.5, np.nan, 1.0),
            "huge": rng.normal(0, 1e12, n),
        }[kind]
        ex.push_ppg(t, np.column_stack((x, x, x, np.zeros(n))))
        ex.push_resp(int(t[-1]), float(rng.choice([0.0, 15.0, np.nan])))
        f = ex.features(int(t[-1]))
        assert np.all(np.isfinite(f.values))
        assert np.all(f.values[~f.mask] == 0.0)
