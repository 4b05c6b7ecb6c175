"""Simulated Verity PPG: neurokit measures the simulator's heart rate; stream, range, faults, determinism."""

from __future__ import annotations

import neurokit2 as nk
import numpy as np
import pytest

from services.estimator.ppg import combine_channels
from sim.signals.ppg import FULL_SCALE, PpgSynth, cardiac_drive

NS = 1_000_000_000
STEP_NS = 100_000_000


def run(synth: PpgSynth, seconds: float, hr: float = 70.0, hrv: float = 1.0, **kwargs):
    parts = [synth.step(k * STEP_NS, hr, hrv, **kwargs) for k in range(1, int(seconds * 10) + 1)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


@pytest.mark.parametrize("fs", [55.0, 135.0])
@pytest.mark.parametrize("hr", [60.0, 95.0])
def test_neurokit_beat_rate_matches_ground_truth_heart_rate(fs, hr):
    synth = PpgSynth(fs, np.random.default_rng(1))
    _, x = run(synth, 60, hr=hr)
    beats = synth.pop_beats()
    pulse, _, _ = combine_channels(x)
    signals, _ = nk.ppg_process(pulse, sampling_rate=int(fs))
    peaks = np.flatnonzero(signals["PPG_Peaks"].to_numpy()) / fs
    inner = (peaks > 5) & (peaks < 55)
    nk_hr = 60.0 / np.mean(np.diff(peaks[inner]))
    gt = beats / NS
    gt_hr = 60.0 / np.mean(np.diff(gt[(gt > 5) & (gt < 55)]))
    assert nk_hr == pytest.approx(gt_hr, abs=2.0)
    assert gt_hr == pytest.approx(hr, abs=3.0)


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_stream_is_on_the_sample_grid_and_seamless_across_calls(fs):
    synth = PpgSynth(fs, np.random.default_rng(2), t0_ns=5 * NS)
    t1, x1 = synth.step(6 * NS + 3, 70.0)
    t2, x2 = synth.step(7 * NS, 70.0)
    t = np.concatenate((t1, t2))
    np.testing.assert_array_equal(t, 5 * NS + np.rint(np.arange(len(t)) * NS / fs).astype(np.int64))
    assert t[-1] <= 7 * NS < t[-1] + NS / fs
    pulse, _, _ = combine_channels(np.concatenate((x1, x2)))
    jump = abs(pulse[len(t1)] - pulse[len(t1) - 1])
    assert jump < 3 * np.percentile(np.abs(np.diff(pulse)), 99)


def test_counts_are_22_bit_integers_around_a_dc_level_with_a_lower_ambient():
    _, x = run(PpgSynth(55.0, np.random.default_rng(3)), 10)
    assert x.dtype == np.int32 and x.shape[1] == 4
    assert x.min() >= -(2**21) and x.max() <= FULL_SCALE
    green, ambient = x[:, :3], x[:, 3]
    assert np.all(green.mean(axis=0) > 5e5) and ambient.mean() < 0.1 * green.mean()
    # The pulse is about 1 % of the DC (the default perfusion).
    ac = np.percentile(green[:, 0], 95) - np.percentile(green[:, 0], 5)
    assert 0.003 < ac / green[:, 0].mean() < 0.03


def test_stress_raises_heart_rate_and_lowers_rmssd_of_the_beats():
    def beats(stress: float) -> np.ndarray:
        synth = PpgSynth(135.0, np.random.default_rng(4))
        hr, hrv = cardiac_drive(stress)
        run(synth, 120, hr=hr, hrv=hrv)
        return np.diff(synth.pop_beats()) / 1e6

    calm, tense = beats(0.0), beats(1.0)
    assert 60_000 / tense.mean() > 60_000 / calm.mean() + 15
    rmssd = lambda rr: np.sqrt(np.mean(np.diff(rr) ** 2))  # noqa: E731
    assert rmssd(tense) < 0.5 * rmssd(calm)
    assert 20 < rmssd(calm) < 60


def test_motion_adds_artefacts_in_proportion():
    def spread(motion: float) -> float:
        _, x = run(PpgSynth(55.0, np.random.default_rng(5)), 20, motion=motion)
        return float(np.std(np.diff(combine_channels(x)[0])))

    assert spread(0.0) < spread(0.5) < spread(1.5)


def test_flatline_repeats_the_last_sample():
    synth = PpgSynth(55.0, np.random.default_rng(6))
    _, before = synth.step(2 * NS, 70.0)
    _, flat = synth.step(4 * NS, 70.0, fault="flatline")
    assert np.all(flat == before[-1])


def test_clipping_pins_the_greens_at_full_scale():
    synth = PpgSynth(55.0, np.random.default_rng(7))
    _, x = synth.step(10 * NS, 70.0, fault="clipping")
    pinned = np.mean(x[:, :3] == FULL_SCALE)
    assert 0.2 < pinned < 0.95
    assert np.all(x[:, :3] <= FULL_SCALE)


def test_dropout_emits_nothing_and_the_stream_resumes_on_its_grid():
    synth = PpgSynth(55.0, np.random.default_rng(8))
    synth.step(2 * NS, 70.0)
    t_gap, x_gap = synth.step(5 * NS, 70.0, fault="dropout")
    t_after, _ = synth.step(6 * NS, 70.0)
    assert len(t_gap) == 0 and x_gap.shape == (0, 4)
    assert t_after[0] == np.rint(np.ceil(5 * 55.0 + 1e-9) * NS / 55.0)


def test_ground_truth_beats_are_popped_once():
    synth = PpgSynth(55.0, np.random.default_rng(9))
    synth.step(10 * NS, 60.0)
    first = synth.pop_beats()
    assert 8 <= len(first) <= 12 and np.all(np.diff(first) > 0)
    assert len(synth.pop_beats()) == 0


def test_same_seed_gives_identical_output():
    a = run(PpgSynth(135.0, np.random.default_rng(10)), 5, motion=0.3)
    b = run(PpgSynth(135.0, np.random.default_rng(10)), 5, motion=0.3)
    c = run(PpgSynth(135.0, np.random.default_rng(11)), 5, motion=0.3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1])


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="not a Verity rate"):
        PpgSynth(100.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown PPG fault"):
        PpgSynth(55.0, np.random.default_rng(0)).step(NS, 70.0, fault="smoke")
