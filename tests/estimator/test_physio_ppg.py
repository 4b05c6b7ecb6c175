"""PPG stages: channel combination, causal band-pass, incremental Elgendi beats, the bounded ring."""

from __future__ import annotations

import neurokit2 as nk
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from services.estimator.ppg import CausalBandpass, CausalElgendi, TimedRing, combine_channels

NS = 1_000_000_000


def test_verity_channels_are_green_mean_minus_ambient_negated():
    raw = np.array([[100.0, 110.0, 120.0, 10.0], [90.0, 100.0, 110.0, 10.0]])
    pulse, quality, has_dc = combine_channels(raw)
    np.testing.assert_allclose(pulse, [-100.0, -90.0])
    np.testing.assert_allclose(quality, [110.0, 100.0])
    assert has_dc


def test_a_one_dimensional_batch_is_taken_as_a_pulse_waveform():
    pulse, quality, has_dc = combine_channels(np.array([0.1, 0.5, 0.2]))
    np.testing.assert_allclose(pulse, [0.1, 0.5, 0.2])
    np.testing.assert_allclose(quality, pulse)
    assert not has_dc


def test_bandpass_in_chunks_equals_one_pass_and_keeps_only_the_cardiac_band():
    fs = 55.0
    t = np.arange(int(60 * fs)) / fs
    x = 1e6 + 1e4 * np.sin(2 * np.pi * 1.2 * t) + 5e3 * np.sin(2 * np.pi * 20 * t) + 5e3 * np.sin(2 * np.pi * 0.1 * t)
    chunked = CausalBandpass(fs)
    y = np.concatenate([chunked(x[i : i + 13]) for i in range(0, len(x), 13)])
    np.testing.assert_allclose(y, CausalBandpass(fs)(x), rtol=0, atol=1e-6)
    tail = y[len(y) // 2 :]
    amp = lambda f: 2 * abs(np.mean(tail * np.exp(-2j * np.pi * f * t[len(y) // 2 :])))  # noqa: E731
    assert amp(1.2) == pytest.approx(1e4, rel=0.1)
    assert amp(20.0) < 0.1 * 5e3
    assert amp(0.1) < 0.1 * 5e3
    assert abs(np.mean(tail)) < 50


def test_bandpass_starting_on_a_dc_level_has_no_step_transient():
    y = CausalBandpass(135.0)(np.full(500, 1.2e6))
    assert np.max(np.abs(y)) < 1e-3


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_causal_beats_are_neurokits_beats_shifted_by_the_filter_delay(fs):
    x = nk.ppg_simulate(duration=60, sampling_rate=int(fs), heart_rate=75, random_state=11)
    t = np.rint(np.arange(len(x)) * NS / fs).astype(np.int64)
    bandpass, detector = CausalBandpass(fs), CausalElgendi(fs)
    beats = []
    for i in range(0, len(x), 9):
        beats += detector.push(t[i : i + 9], bandpass(x[i : i + 9]))
    mine = np.array([b.t_ns for b in beats]) / NS
    ref = nk.ppg_findpeaks(nk.ppg_clean(x, sampling_rate=int(fs)), sampling_rate=int(fs))["PPG_Peaks"] / fs
    ref = ref[(ref > 2) & (ref < 58)]
    nearest = np.abs(mine[None] - ref[:, None]).min(axis=1)
    assert np.all(nearest < 3 / fs)
    assert abs(len(mine[(mine > 2) & (mine < 58)]) - len(ref)) <= 1


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_a_beat_is_known_within_a_second_of_its_peak(fs):
    x = nk.ppg_simulate(duration=30, sampling_rate=int(fs), heart_rate=70, random_state=2)
    t = np.rint(np.arange(len(x)) * NS / fs).astype(np.int64)
    beats = CausalElgendi(fs).push(t, CausalBandpass(fs)(x))
    lag_s = np.array([b.detected_t_ns - b.t_ns for b in beats]) / NS
    # At least the centring delay (~0.33 s), at most a wave plus that delay.
    assert np.all(lag_s >= 0.3) and np.all(lag_s < 1.0)


def test_beats_are_at_least_300_ms_apart():
    fs = 135.0
    t_s = np.arange(int(20 * fs)) / fs
    x = np.sin(2 * np.pi * 4.0 * t_s)  # 240 bpm: faster than the detector allows
    t = np.rint(t_s * NS).astype(np.int64)
    beats = CausalElgendi(fs).push(t, CausalBandpass(fs)(x))
    assert np.min(np.diff([b.t_ns for b in beats])) > 0.3 * NS


def test_ring_window_is_half_open_and_keeps_the_newest_rows():
    ring = TimedRing(5, 1)
    ring.extend(np.arange(1, 9, dtype=np.int64), np.arange(1, 9, dtype=float))
    t, v = ring.window(0, 100)
    np.testing.assert_array_equal(t, [4, 5, 6, 7, 8])
    t, v = ring.window(5, 7)
    np.testing.assert_array_equal(t, [6, 7])
    np.testing.assert_array_equal(v[:, 0], [6.0, 7.0])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12), st.lists(st.integers(1, 30), min_size=1, max_size=40))
def test_ring_matches_the_last_capacity_rows_of_everything_appended(capacity, sizes):
    ring = TimedRing(capacity, 2)
    appended: list[int] = []
    for n in sizes:
        t = np.arange(len(appended), len(appended) + n, dtype=np.int64)
        ring.extend(t, np.column_stack((t, -t)).astype(float))
        appended += t.tolist()
        got_t, got_v = ring.window(-1, len(appended))
        expect = appended[-capacity:]
        np.testing.assert_array_equal(got_t, expect)
        np.testing.assert_array_equal(got_v[:, 1], -np.array(expect, float))


def test_ring_refuses_a_zero_capacity():
    with pytest.raises(ValueError, match="capacity"):
        TimedRing(0, 1)


def test_bandpass_matches_scipy_design():
    sos = signal.butter(2, (0.5, 8.0), btype="bandpass", fs=55.0, output="sos")
    x = np.random.default_rng(0).normal(size=400)
    zi = signal.sosfilt_zi(sos) * x[0]
    np.testing.assert_allclose(CausalBandpass(55.0)(x), signal.sosfilt(sos, x, zi=zi)[0])
