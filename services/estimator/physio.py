"""Causal physiology features: 16 values and their availability mask at any time t from samples up to t.

PPG (forearm, Polar Verity Sense) → cleaning, Elgendi beats, HRV, waveform moments; radar (HLK-LD6002) breath
rate → respiration statistics; plus quality descriptors (REFERENCE.md §Physiology). A feature that cannot be
computed has mask False and value 0.0.

  hr_mean_bpm         60 000 / MeanNN of the accepted RR (≥ 3) whose both beats lie in the window
  rmssd_ms, sdnn_ms   NeuroKit conventions; RMSSD and pNN50 need ≥ 2 successive differences of adjacent
  pnn50               accepted RR; pNN50 in %, over len(d) + 1 as NeuroKit (the number of RR of one unbroken chain)
  ppg_std             std of the cleaned (band-passed) waveform, in input units (raw counts for the Verity)
  ppg_skew            skewness and excess kurtosis of the cleaned waveform (masked when it is flat)
  ppg_kurtosis
  ppg_perfusion_pct   5–95 % span of the cleaned waveform over the DC light level (multi-channel raw input only)
  ppg_pulse_amp       mean height of the detected systolic peaks in the cleaned waveform (≥ 3 beats)
  resp_rate_mean_bpm  mean and std (ddof 1, ≥ 2 readings) of the radar breath rate
  resp_rate_std_bpm
  resp_coverage       radar readings received / expected (resp_rate_hz · window)
  coverage            PPG samples received / expected (rate · window), at most 1
  flatline            share of |diff| < 1 % of max |diff| of the raw signal
  clipping            share of raw samples within 0.5 % of the window's range from its extremes
  rr_outlier_frac     share of RR that are implausible (outside 300–2000 ms) or > 20 % off the median of the
                      last 9 plausible RR
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.estimator.hrv import MAX_LAG_NS, MIN_RR_FOR_MEAN, RRTracker
from services.estimator.ppg import (
    NS_PER_S,
    CausalBandpass,
    CausalElgendi,
    FeatureRow,
    TimedRing,
    combine_channels,
)

PHYSIO_FEATURE_NAMES: tuple[str, ...] = (
    "hr_mean_bpm",
    "rmssd_ms",
    "sdnn_ms",
    "pnn50",
    "ppg_std",
    "ppg_skew",
    "ppg_kurtosis",
    "ppg_perfusion_pct",
    "ppg_pulse_amp",
    "resp_rate_mean_bpm",
    "resp_rate_std_bpm",
    "resp_coverage",
    "coverage",
    "flatline",
    "clipping",
    "rr_outlier_frac",
)

# LD6002 specified breath-rate range (REFERENCE.md §HLK-LD6002); 0 means "no reading".
BREATH_RANGE_BPM = (9.0, 48.0)
FLAT_DIFF_REL = 0.01
CLIP_RANGE_REL = 0.005
FLATLINE_NO_WAVEFORM = 0.9
# Waveform statistics need this much signal in the window (seconds, at most half the window).
MIN_PPG_S = 2.0
# A stream whose timestamps say another rate than configured (some firmware reports 135 Hz but streams 55 Hz)
# is re-tuned to the timestamps once this far off.
RATE_MISMATCH_REL = 0.2
RATE_CHECK_INTERVALS = 32
# Timestamps claiming a rate outside this range are not a PPG stream to re-tune to (the filter needs > 16 Hz).
RETUNE_RANGE_HZ = (20.0, 1000.0)
# Ring headroom: the window stays whole for streams up to this much faster than the configured rate.
RING_HEADROOM = 1.5


@dataclass(frozen=True, slots=True)
class PhysioFeatures:
    """Physiology features at one time: `values` (float32) and `mask` (bool), both ordered as `names`."""

    values: np.ndarray
    mask: np.ndarray
    names: tuple[str, ...] = PHYSIO_FEATURE_NAMES

    def as_dict(self) -> dict[str, float | None]:
        """Name → value, None where masked."""
        return {n: (float(v) if m else None) for n, v, m in zip(self.names, self.values, self.mask, strict=True)}


@dataclass(slots=True)
class PhysioCounts:
    """What the extractor accepted and what it dropped, and why."""

    ppg_samples: int = 0
    ppg_late_dropped: int = 0
    ppg_nonfinite_dropped: int = 0
    ppg_batches_refused: int = 0
    ppg_gaps: int = 0
    ppg_rate_retunes: int = 0
    clock_resets: int = 0
    resp_readings: int = 0
    resp_no_reading: int = 0
    resp_out_of_range: int = 0
    resp_late_dropped: int = 0


class PhysioExtractor:
    """Incremental physiology features over a sliding window (default 10 s), queried at any rate.

    Beats are detected as samples are pushed; `features(t)` only summarises what the window holds, so a 10 Hz
    query costs a few vectorised passes over ≤ window·rate samples. A gap longer than `gap_s` restarts the filter
    and the beat chain (no RR spans a gap); coverage shows the missing samples.
    """

    def __init__(
        self, ppg_rate_hz: float, window_s: float = 10.0, *, resp_rate_hz: float = 1.0, gap_s: float = 0.5
    ) -> None:
        if window_s <= 0 or resp_rate_hz <= 0 or gap_s <= 0:
            raise ValueError(f"window_s, resp_rate_hz, gap_s must be > 0, got {window_s}, {resp_rate_hz}, {gap_s}")
        self.window_s = float(window_s)
        self.resp_rate_hz = float(resp_rate_hz)
        self.counts = PhysioCounts()
        self._w_ns = int(window_s * NS_PER_S)
        self._gap_ns = int(gap_s * NS_PER_S)
        self._has_dc = False
        self._rr = RRTracker(window_s)
        self._beats = TimedRing(int(np.ceil(window_s / 0.3)) + 8, 2)
        self._resp = TimedRing(int(np.ceil(window_s * resp_rate_hz * 4)) + 8, 1)
        self._last_resp_ns: int | None = None
        self._ppg = TimedRing(self._ring_capacity(float(ppg_rate_hz)), 2)
        self._recent_dt = np.zeros(0, np.int64)
        self._tune(float(ppg_rate_hz))

    @property
    def ppg_rate_hz(self) -> float:
        """The PPG rate in use: the configured one, or the one the timestamps showed."""
        return self._rate

    def _tune(self, rate_hz: float) -> None:
        self._rate = rate_hz
        self._bandpass = CausalBandpass(rate_hz)
        self._detector = CausalElgendi(rate_hz)
        self._rr.reset(reference=False)  # RR from the mis-tuned detector are no reference
        if self._ppg.capacity < self._ring_capacity(rate_hz):
            self._ppg = TimedRing(self._ring_capacity(rate_hz), 2)

    def _ring_capacity(self, rate_hz: float) -> int:
        return int(np.ceil(self.window_s * rate_hz * RING_HEADROOM)) + 64

    def reset(self) -> None:
        """Forget all samples, beats and readings (e.g. after the device clock was re-estimated)."""
        self._ppg.clear()
        self._beats.clear()
        self._resp.clear()
        self._rr.clear()
        self._last_resp_ns = None
        self._recent_dt = self._recent_dt[:0]
        self._restart_chain()

    def _restart_chain(self) -> None:
        self._bandpass.reset()
        self._detector.reset()
        self._rr.reset()

    def push_ppg(self, t_ns: np.ndarray, ppg: np.ndarray) -> int:
        """Add a batch of PPG samples (shape (n,) or (n, channels), see `combine_channels`); returns how many were
        kept. Non-finite samples and samples not newer than the last one are dropped and counted; a batch whose
        timestamps are not increasing is refused and counted."""
        t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        pulse, raw, has_dc = combine_channels(ppg)
        if len(t) != len(pulse):
            raise ValueError(f"PPG batch has {len(t)} timestamps but {len(pulse)} samples")
        x = np.column_stack((pulse, raw))
        finite = np.isfinite(x).all(axis=1)
        self.counts.ppg_nonfinite_dropped += int(len(x) - finite.sum())
        t, x = t[finite], x[finite]
        t, x = self._drop_late(t, x)
        if len(t) == 0:
            return 0
        if np.any(np.diff(t) <= 0):
            self.counts.ppg_batches_refused += 1
            return 0
        self._has_dc = has_dc
        self._maybe_retune(t)
        cuts = np.flatnonzero(np.diff(t) > self._gap_ns) + 1
        for seg_t, seg_x in zip(np.split(t, cuts), np.split(x, cuts), strict=True):
            self._ingest(seg_t, seg_x[:, 0], seg_x[:, 1])
        self.counts.ppg_samples += len(t)
        return len(t)

    def _drop_late(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        last = self._ppg.last_t
        if last is None or len(t) == 0:
            return t, x
        if t[-1] < last - self._w_ns:
            # A whole batch more than a window in the past: the source clock jumped back, not a late frame.
            self.counts.clock_resets += 1
            self.reset()
            return t, x
        fresh = t > last
        self.counts.ppg_late_dropped += int(len(t) - fresh.sum())
        return t[fresh], x[fresh]

    def _maybe_retune(self, t: np.ndarray) -> None:
        last = self._ppg.last_t
        dt = np.diff(t) if last is None else np.diff(np.concatenate(([last], t)))
        self._recent_dt = np.concatenate((self._recent_dt, dt[dt <= self._gap_ns]))[-RATE_CHECK_INTERVALS:]
        if len(self._recent_dt) < RATE_CHECK_INTERVALS:
            return
        seen_hz = NS_PER_S / float(np.median(self._recent_dt))
        plausible = RETUNE_RANGE_HZ[0] <= seen_hz <= RETUNE_RANGE_HZ[1]
        if plausible and abs(seen_hz / self._rate - 1.0) > RATE_MISMATCH_REL:
            self.counts.ppg_rate_retunes += 1
            self._tune(seen_hz)

    def _ingest(self, t: np.ndarray, pulse: np.ndarray, raw: np.ndarray) -> None:
        last = self._ppg.last_t
        if last is not None and t[0] - last > self._gap_ns:
            self.counts.ppg_gaps += 1
            self._restart_chain()
        clean = self._bandpass(pulse)
        for beat in self._detector.push(t, clean):
            self._rr.add_beat(beat.t_ns, beat.detected_t_ns)
            row = np.array([[(beat.t_ns - beat.detected_t_ns) / 1e6, beat.height]])
            self._beats.extend(np.array([beat.detected_t_ns], np.int64), row)
        self._ppg.extend(t, np.column_stack((raw, clean)))

    def push_resp(self, t_ns: int, breath_bpm: float) -> bool:
        """Add one radar breath-rate reading; 0, non-finite or outside 9–48 bpm is no reading. Returns whether
        it was kept."""
        t = int(t_ns)
        if self._last_resp_ns is not None and t <= self._last_resp_ns:
            self.counts.resp_late_dropped += 1
            return False
        self._last_resp_ns = t
        bpm = float(breath_bpm)
        if not np.isfinite(bpm) or bpm == 0.0:
            self.counts.resp_no_reading += 1
            return False
        if not BREATH_RANGE_BPM[0] <= bpm <= BREATH_RANGE_BPM[1]:
            self.counts.resp_out_of_range += 1
            return False
        self._resp.extend(np.array([t], np.int64), np.array([[bpm]]))
        self.counts.resp_readings += 1
        return True

    def features(self, t_ns: int) -> PhysioFeatures:
        """Features of the window (t − window, t], from samples and beats known by t. Meant for t at or near
        the newest sample: the buffers hold one window plus headroom, older samples are gone."""
        t = int(t_ns)
        row = FeatureRow(PHYSIO_FEATURE_NAMES)
        self._ppg_features(row, t)
        self._beat_features(row, t)
        self._resp_features(row, t)
        return PhysioFeatures(values=row.values, mask=row.mask)

    def _ppg_features(self, row: FeatureRow, t: int) -> None:
        tw, v = self._ppg.window(t - self._w_ns, t)
        expected = self.window_s * self._rate
        row.set("coverage", min(1.0, len(tw) / expected))
        if len(tw) < max(8.0, min(MIN_PPG_S, self.window_s / 2) * self._rate):
            return
        raw, clean = v[:, 0], v[:, 1]
        flat = flatline_fraction(raw)
        row.set("flatline", flat)
        row.set("clipping", clipping_fraction(raw))
        moments = waveform_moments(clean)
        row.set("ppg_std", moments["ppg_std"])
        # A flat sensor has no waveform left: the filter's decaying tail would give skew and kurtosis of nothing.
        if flat < FLATLINE_NO_WAVEFORM:
            row.set("ppg_skew", moments["ppg_skew"])
            row.set("ppg_kurtosis", moments["ppg_kurtosis"])
            if self._has_dc:
                row.set("ppg_perfusion_pct", perfusion_pct(raw, clean))

    def _beat_features(self, row: FeatureRow, t: int) -> None:
        hrv = self._rr.stats(t, self.window_s)
        row.set("hr_mean_bpm", hrv.hr_mean_bpm)
        row.set("rmssd_ms", hrv.rmssd_ms)
        row.set("sdnn_ms", hrv.sdnn_ms)
        row.set("pnn50", hrv.pnn50)
        row.set("rr_outlier_frac", hrv.rr_outlier_frac)
        known, v = self._beats.window(t - self._w_ns - MAX_LAG_NS, t)
        in_window = known + (v[:, 0] * 1e6).astype(np.int64) > t - self._w_ns
        heights = v[in_window, 1]
        if len(heights) >= MIN_RR_FOR_MEAN:
            row.set("ppg_pulse_amp", float(np.mean(heights)))

    def _resp_features(self, row: FeatureRow, t: int) -> None:
        _, v = self._resp.window(t - self._w_ns, t)
        bpm = v[:, 0]
        row.set("resp_coverage", min(1.0, len(bpm) / (self.window_s * self.resp_rate_hz)))
        if len(bpm) >= 1:
            row.set("resp_rate_mean_bpm", float(np.mean(bpm)))
        if len(bpm) >= 2:
            row.set("resp_rate_std_bpm", float(np.std(bpm, ddof=1)))


def waveform_moments(clean: np.ndarray) -> dict[str, float]:
    """Std, skewness and excess kurtosis of the cleaned waveform; shape moments are NaN for a flat signal."""
    c = clean - clean.mean()
    m2 = float(np.dot(c, c)) / len(c)
    std = np.sqrt(m2)
    if m2 <= 1e-12 * max(1.0, float(np.max(np.abs(clean)))) ** 2:
        return {"ppg_std": std, "ppg_skew": float("nan"), "ppg_kurtosis": float("nan")}
    c2 = c * c
    m3 = float(np.mean(c2 * c))
    m4 = float(np.mean(c2 * c2))
    return {"ppg_std": std, "ppg_skew": m3 / m2**1.5, "ppg_kurtosis": m4 / m2**2 - 3.0}


def perfusion_pct(raw: np.ndarray, clean: np.ndarray) -> float:
    """Perfusion index: pulse amplitude (5–95 % span of the cleaned signal) over the DC light level, in %."""
    dc = abs(float(np.mean(raw)))
    if dc <= 0.0:
        return float("nan")
    # Order statistics by partition: a full percentile call costs several times more at 10 Hz.
    k5, k95 = int(0.05 * (len(clean) - 1)), int(0.95 * (len(clean) - 1))
    part = np.partition(clean, (k5, k95))
    return 100.0 * float(part[k95] - part[k5]) / dc


def flatline_fraction(raw: np.ndarray) -> float:
    """Share of successive differences below 1 % of the largest one (1.0 for a constant signal)."""
    d = np.abs(np.diff(raw))
    top = float(d.max()) if len(d) else 0.0
    if top == 0.0:
        return 1.0
    return float(np.count_nonzero(d < FLAT_DIFF_REL * top)) / len(d)


def clipping_fraction(raw: np.ndarray) -> float:
    """Share of samples within 0.5 % of the window's range from its minimum or maximum (1.0 when constant)."""
    lo, hi = float(raw.min()), float(raw.max())
    span = hi - lo
    if span == 0.0:
        return 1.0
    margin = CLIP_RANGE_REL * span
    return float(np.count_nonzero((raw <= lo + margin) | (raw >= hi - margin))) / len(raw)
