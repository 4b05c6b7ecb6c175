"""PhysioExtractor against neurokit2 (test-only oracle) and the simulator's ground truth."""

from __future__ import annotations

import neurokit2 as nk
import numpy as np
import pytest
from scipy.signal import resample_poly

from services.estimator.physio import PHYSIO_FEATURE_NAMES, PhysioExtractor
from services.estimator.ppg import combine_channels
from sim.signals.ppg import PpgSynth, cardiac_drive

NS = 1_000_000_000
STEP_NS = 100_000_000


def stream_nk(fs: float, seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    x = nk.ppg_simulate(duration=seconds, sampling_rate=int(fs), heart_rate=70, random_state=seed)
    return np.rint(np.arange(len(x)) * (NS / fs)).astype(np.int64), x


def stream_sim(fs: float, seconds: float, seed: int, hr: float = 70.0, hrv: float = 1.0):
    synth = PpgSynth(fs, np.random.default_rng(seed))
    parts = [synth.step(k * STEP_NS, hr, hrv) for k in range(1, int(seconds * 10) + 1)]
    t = np.concatenate([p[0] for p in parts])
    return t, np.concatenate([p[1] for p in parts]), synth.pop_beats()


def run(extractors: list[PhysioExtractor], t: np.ndarray, x: np.ndarray, query_s: np.ndarray) -> list[list]:
    """Push in 100 ms batches (as a live stream) and collect each extractor's features at the query times."""
    out: list[list] = [[] for _ in extractors]
    wanted = set(np.rint(query_s * 10).astype(int).tolist())
    ends = np.searchsorted(t, np.arange(1, t[-1] // STEP_NS + 2) * STEP_NS, side="right")
    starts = np.concatenate(([0], ends[:-1]))
    for k, (a, b) in enumerate(zip(starts, ends, strict=True), start=1):
        for ex in extractors:
            ex.push_ppg(t[a:b], x[a:b])
        if k in wanted:
            for ex, acc in zip(extractors, out, strict=True):
                acc.append(ex.features(k * STEP_NS).as_dict())
    return out


def nk_peaks(signal: np.ndarray, fs: float) -> np.ndarray:
    """neurokit's Elgendi peaks (s), on the signal upsampled to ≥ 500 Hz so that the oracle's whole-sample peak
    times (18 ms apart at 55 Hz) do not dominate RMSSD."""
    up = int(np.ceil(500 / fs))
    fine = resample_poly(signal, up, 1)
    cleaned = nk.ppg_clean(fine, sampling_rate=int(fs * up))
    return nk.ppg_findpeaks(cleaned, sampling_rate=int(fs * up))["PPG_Peaks"] / (fs * up)


def nk_reference(peaks_s: np.ndarray, t_s: float, window_s: float) -> tuple[float, float]:
    """Mean HR and RMSSD by neurokit over the peaks in (t − window, t − 0.5 s]."""
    sel = peaks_s[(peaks_s > t_s - window_s) & (peaks_s <= t_s - 0.5)]
    hrv = nk.hrv_time(np.rint(sel * 1000).astype(int), sampling_rate=1000)
    return 60_000.0 / float(hrv["HRV_MeanNN"].iloc[0]), float(hrv["HRV_RMSSD"].iloc[0])


def unambiguous_times(peaks_s: np.ndarray, window_s: float, lo: float, hi: float) -> np.ndarray:
    """Query times in the recording's interior at which both sides see the same beats: no peak in the span where
    the causal decision (0.3–0.75 s after a peak) may or may not have happened, none at the window's start."""
    q = np.arange(lo, hi, 0.1)
    undecided = (peaks_s[None] > q[:, None] - 0.75) & (peaks_s[None] <= q[:, None] - 0.3)
    at_start = np.abs(peaks_s[None] - (q[:, None] - window_s)) < 0.05
    return q[~(undecided | at_start).any(axis=1)]


def assert_matches_neurokit(t, x, fs, peaks_s):
    # Interior of the recording: neurokit's zero-phase filters are unreliable near both ends.
    query_s = unambiguous_times(peaks_s, 10.0, 35.0, 75.0)
    (feats,) = run([PhysioExtractor(fs)], t, x, query_s)
    # neurokit keeps every RR; compare where the extractor's 20 % outlier screen rejected none either.
    clean = [(q, f) for q, f in zip(query_s, feats, strict=True) if f["rr_outlier_frac"] == 0.0]
    assert len(clean) >= len(query_s) // 2
    for q, f in clean:
        hr_ref, rmssd_ref = nk_reference(peaks_s, q, 10.0)
        assert f["hr_mean_bpm"] == pytest.approx(hr_ref, abs=2.0)
        assert f["rmssd_ms"] == pytest.approx(rmssd_ref, rel=0.15)


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_hr_and_rmssd_match_neurokit_on_neurokit_ppg(fs):
    t, x = stream_nk(fs, 80, seed=5)
    assert_matches_neurokit(t, x, fs, nk_peaks(x, fs))


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_hr_and_rmssd_match_neurokit_on_simulated_verity_ppg(fs):
    t, x, _ = stream_sim(fs, 80, seed=2)
    pulse, _, _ = combine_channels(x)
    assert_matches_neurokit(t, x, fs, nk_peaks(pulse, fs))


@pytest.mark.parametrize("fs", [55.0, 135.0])
def test_hrv_tracks_simulator_ground_truth_in_10s_windows(fs):
    t, x, beats_ns = stream_sim(fs, 70, seed=3)
    query_s = np.arange(15.0, 70.0, 2.0)
    (feats,) = run([PhysioExtractor(fs)], t, x, query_s)
    hr_err, rmssd_rel = [], []
    beats_s = beats_ns / NS
    for q, f in zip(query_s, feats, strict=True):
        sel = beats_s[(beats_s > q - 10.0) & (beats_s <= q - 0.5)]
        rr = np.diff(sel) * 1000
        hr_err.append(f["hr_mean_bpm"] - 60_000 / rr.mean())
        rmssd_rel.append(f["rmssd_ms"] / np.sqrt(np.mean(np.diff(rr) ** 2)) - 1)
    assert np.max(np.abs(hr_err)) < 1.0
    assert np.median(np.abs(rmssd_rel)) < 0.08


def test_stress_raises_hr_and_lowers_rmssd():
    calm_hr, calm_hrv = cardiac_drive(0.0)
    stress_hr, stress_hrv = cardiac_drive(1.0)
    query = np.array([40.0])
    (calm,) = run([PhysioExtractor(135.0, 30.0)], *stream_sim(135.0, 41, 4, calm_hr, calm_hrv)[:2], query)
    (tense,) = run([PhysioExtractor(135.0, 30.0)], *stream_sim(135.0, 41, 4, stress_hr, stress_hrv)[:2], query)
    assert tense[0]["hr_mean_bpm"] > calm[0]["hr_mean_bpm"] + 15
    assert tense[0]["rmssd_ms"] < 0.6 * calm[0]["rmssd_ms"]


def test_feature_vector_has_16_named_values_and_masks():
    f = PhysioExtractor(55.0).features(0)
    assert len(PHYSIO_FEATURE_NAMES) == 16 == len(set(PHYSIO_FEATURE_NAMES))
    assert f.names == PHYSIO_FEATURE_NAMES
    assert f.values.dtype == np.float32 and f.values.shape == (16,)
    assert f.mask.dtype == bool and f.mask.shape == (16,)
    for name in ("hr_mean_bpm", "rmssd_ms", "sdnn_ms", "pnn50", "resp_rate_mean_bpm"):
        assert name in PHYSIO_FEATURE_NAMES
    for name in ("coverage", "flatline", "clipping", "rr_outlier_frac"):
        assert name in PHYSIO_FEATURE_NAMES


def test_nothing_received_masks_everything_but_coverage_at_zero():
    f = PhysioExtractor(55.0).features(20 * NS).as_dict()
    assert f["coverage"] == 0.0 and f["resp_coverage"] == 0.0
    assert all(v is None for k, v in f.items() if k not in ("coverage", "resp_coverage"))


def test_features_at_t_ignore_samples_pushed_after_t():
    t, x, _ = stream_sim(55.0, 23, seed=6)
    cut = int(np.searchsorted(t, 20 * NS, side="right"))
    live, ahead = PhysioExtractor(55.0), PhysioExtractor(55.0)
    for i in range(0, cut, 7):
        live.push_ppg(t[i : min(i + 7, cut)], x[i : min(i + 7, cut)])
    # Samples up to 3 s past the query time (they arrive in batches ahead of the estimate clock).
    for i in range(0, len(t), 7):
        ahead.push_ppg(t[i : i + 7], x[i : i + 7])
    a, b = live.features(20 * NS), ahead.features(20 * NS)
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(a.values, b.values)


def test_batching_does_not_change_features():
    t, x, _ = stream_sim(135.0, 25, seed=7)
    whole, bits = PhysioExtractor(135.0), PhysioExtractor(135.0)
    whole.push_ppg(t, x)
    for i in range(0, len(t), 11):
        bits.push_ppg(t[i : i + 11], x[i : i + 11])
    np.testing.assert_array_equal(whole.features(int(t[-1])).values, bits.features(int(t[-1])).values)


def test_memory_is_bounded_over_a_long_session():
    synth = PpgSynth(135.0, np.random.default_rng(8))
    ex = PhysioExtractor(135.0)
    for k in range(1, 3001):
        ex.push_ppg(*synth.step(k * STEP_NS, 70, 1.0))
    rings = (ex._ppg, ex._beats, ex._resp, ex._rr._rows)
    assert all(len(r) <= r.capacity for r in rings)
    assert ex._ppg.capacity <= 10 * 135 * 2
    assert ex.features(3000 * STEP_NS).as_dict()["coverage"] == pytest.approx(1.0, abs=0.01)


def test_stream_at_another_rate_than_configured_is_retuned_to_its_timestamps():
    t, x, beats = stream_sim(55.0, 40, seed=9)
    ex = PhysioExtractor(135.0)
    (feats,) = run([ex], t, x, np.array([35.0]))
    assert ex.ppg_rate_hz == pytest.approx(55.0, rel=0.01)
    assert ex.counts.ppg_rate_retunes == 1
    rr = np.diff(beats[(beats > 25 * NS) & (beats <= 34.5 * NS)]) / 1e6
    assert feats[0]["hr_mean_bpm"] == pytest.approx(60_000 / rr.mean(), abs=2.0)
    assert feats[0]["coverage"] == pytest.approx(1.0, abs=0.02)
