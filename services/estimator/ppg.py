"""Causal PPG processing: channel combination, band-pass cleaning and Elgendi beat detection.

REFERENCE.md §Physiology: band-pass 0.5–8 Hz Butterworth (order 2), filtered causally here with persistent state;
Elgendi et al. 2013 systolic peaks with the moving averages centred by delaying the decision ⌊W_beat/2⌋ samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

NS_PER_S = 1_000_000_000

BAND_HZ = (0.5, 8.0)
PEAK_WINDOW_S = 0.111
BEAT_WINDOW_S = 0.667
BEAT_OFFSET = 0.02
MIN_BEAT_DELAY_S = 0.3
# The offline detector offsets its threshold by the mean of the whole squared signal; live, a running mean
# over a few beats' worth of seconds stands in for it.
SQUARED_MEAN_TAU_S = 5.0
# A wave longer than this is not a pulse (motion, a jump): it is dropped rather than buffered without bound.
MAX_WAVE_S = 2.0


class TimedRing:
    """Bounded, time-ordered rows (t_ns, values); the oldest rows are dropped when full.

    Rows live in a buffer twice the capacity, so every window is one contiguous view and appending is
    amortised O(1).
    """

    def __init__(self, capacity: int, width: int) -> None:
        if capacity < 1:
            raise ValueError(f"ring capacity must be ≥ 1, got {capacity}")
        self.capacity = capacity
        self._t = np.zeros(2 * capacity, np.int64)
        self._v = np.zeros((2 * capacity, width))
        self._lo = 0
        self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def last_t(self) -> int | None:
        """Timestamp of the newest row, None when empty."""
        return int(self._t[self._hi - 1]) if self._hi > self._lo else None

    def clear(self) -> None:
        self._lo = self._hi = 0

    def extend(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        """Append rows; `t_ns` must be increasing and not older than `last_t` (the caller checks)."""
        cap = self.capacity
        n = len(t_ns)
        if n >= cap:
            t_ns, values, n = t_ns[-cap:], values[-cap:], cap
            self._lo = self._hi = 0
        if self._hi + n > 2 * cap:
            keep = min(len(self), cap - n)
            self._t[:keep] = self._t[self._hi - keep : self._hi]
            self._v[:keep] = self._v[self._hi - keep : self._hi]
            self._lo, self._hi = 0, keep
        self._t[self._hi : self._hi + n] = t_ns
        self._v[self._hi : self._hi + n] = values.reshape(n, -1)
        self._hi += n
        self._lo = max(self._lo, self._hi - cap)

    def window(self, t_lo_ns: int, t_hi_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows with t_lo < t ≤ t_hi, as views (do not keep them across `extend`)."""
        t = self._t[self._lo : self._hi]
        a = int(np.searchsorted(t, t_lo_ns, side="right"))
        b = int(np.searchsorted(t, t_hi_ns, side="right"))
        return t[a:b], self._v[self._lo + a : self._lo + b]


class FeatureRow:
    """A feature vector being filled: float32 values and a bool mask, in a fixed name order. A value that is not
    finite is not stored: the feature stays masked at 0.0 (never NaN with mask True)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self._index = {n: i for i, n in enumerate(names)}
        self.values = np.zeros(len(names), np.float32)
        self.mask = np.zeros(len(names), bool)

    def set(self, name: str, value: float) -> None:
        if np.isfinite(value):
            i = self._index[name]
            self.values[i] = value
            self.mask[i] = True


def combine_channels(ppg: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """From a PPG batch: the pulse waveform to filter (systolic peaks up), the raw signal that quality descriptors
    and the DC level are read from, and whether that raw signal is a light level (has a DC).

    (n,) or (n, 1): already a pulse waveform (a BVP, `nk.ppg_simulate`): both outputs are the input.
    (n, 3) or (n, 4): Polar Verity raw channels, 3 green (+ ambient). The greens are averaged (they see the same
    tissue; averaging cuts their independent noise), the ambient channel is subtracted (it is the light the
    photodiodes see with the LEDs off, so flicker and daylight cancel), and the result is negated: the raw value is
    received light, and a pulse of blood absorbs light, so systole is a dip in the raw counts. Quality (flatline,
    clipping) is read from the green mean before the ambient subtraction: a saturated ADC pins the greens, and
    subtracting a live ambient value would hide the pinning.
    """
    x = np.asarray(ppg, dtype=np.float64)
    if x.ndim == 1 or (x.ndim == 2 and x.shape[1] == 1):
        x = x.reshape(-1)
        return x, x, False
    if x.ndim != 2 or x.shape[1] not in (3, 4):
        raise ValueError(
            f"PPG batch has shape {x.shape}; expected (n,), (n, 1), (n, 3) green or (n, 4) 3 green + ambient"
        )
    green = x[:, :3].mean(axis=1)
    light = green - x[:, 3] if x.shape[1] == 4 else green
    return -light, green, True


class CausalBandpass:
    """0.5–8 Hz Butterworth band-pass (order 2) applied sample by sample with persistent state."""

    def __init__(self, rate_hz: float) -> None:
        if rate_hz <= 2 * BAND_HZ[1]:
            raise ValueError(f"PPG rate {rate_hz} Hz is too low for an {BAND_HZ[1]} Hz band edge (need > 16 Hz)")
        self._sos = signal.butter(2, BAND_HZ, btype="bandpass", fs=rate_hz, output="sos")
        self._zi_unit = signal.sosfilt_zi(self._sos)
        self._zi: np.ndarray | None = None

    def reset(self) -> None:
        self._zi = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if len(x) == 0:
            return x
        if self._zi is None:
            # Start as if the first value had always been there: the DC level (~10⁶ counts) gives no step.
            self._zi = self._zi_unit * x[0]
        y, self._zi = signal.sosfilt(self._sos, x, zi=self._zi)
        return y


@dataclass(frozen=True, slots=True)
class Beat:
    """A detected systolic peak: its time, height in the cleaned signal, and when it was decided."""

    t_ns: int
    height: float
    detected_t_ns: int


class CausalElgendi:
    """Elgendi 2013 systolic-peak detector run incrementally on cleaned samples.

    y = max(x, 0)²; moving averages of y over 0.111 s (peak) and 0.667 s (beat), both centred, which needs the
    newest ⌊W_beat/2⌋ samples beyond the sample being decided (~0.33 s of delay); a wave is a run where the peak
    average exceeds beat average + 0.02·mean(y); a wave of at least W_peak samples yields its most prominent local
    maximum, at least 0.3 s after the previous beat.
    """

    def __init__(self, rate_hz: float) -> None:
        self._k_peak = max(1, int(np.rint(PEAK_WINDOW_S * rate_hz)))
        self._k_beat = max(self._k_peak, int(np.rint(BEAT_WINDOW_S * rate_hz)))
        self._min_delay_ns = int(np.rint(MIN_BEAT_DELAY_S * rate_hz)) * NS_PER_S / rate_hz
        self._max_wave = int(MAX_WAVE_S * rate_hz)
        self._ema_a = 1.0 - np.exp(-1.0 / (SQUARED_MEAN_TAU_S * rate_hz))
        self.reset()

    def reset(self) -> None:
        """Forget all history (after a gap: samples either side do not belong to one waveform)."""
        self._tail_x = np.zeros(0)
        self._tail_t = np.zeros(0, np.int64)
        self._ema_zi: np.ndarray | None = None
        self._wave_x: list[np.ndarray] = []
        self._wave_t: list[np.ndarray] = []
        self._wave_len = 0
        self._last_beat_ns: int | None = None

    def push(self, t_ns: np.ndarray, x: np.ndarray) -> list[Beat]:
        """Feed cleaned samples; returns the beats decided by them, oldest first."""
        ext_x = np.concatenate((self._tail_x, x))
        ext_t = np.concatenate((self._tail_t, t_ns))
        y = np.maximum(ext_x, 0.0) ** 2
        n_old = len(self._tail_x)
        y_mean = self._running_mean(y[n_old:])
        keep = self._k_beat - 1
        self._tail_x, self._tail_t = ext_x[-keep:] if keep else ext_x[:0], ext_t[-keep:] if keep else ext_t[:0]
        if len(ext_x) < self._k_beat:
            return []
        waves, first = self._wave_flags(y, y_mean, n_old)
        dec = slice(first, first + len(waves))
        # A sample is decided when the sample ⌊kb/2⌋ after it arrives: that is when a beat becomes known.
        t_known = ext_t[first + self._k_beat // 2 : first + self._k_beat // 2 + len(waves)]
        return self._segment(waves, ext_x[dec], ext_t[dec], t_known)

    def _running_mean(self, y_new: np.ndarray) -> np.ndarray:
        a = self._ema_a
        if self._ema_zi is None:
            self._ema_zi = np.array([(1.0 - a) * float(y_new[0])])
        out, self._ema_zi = signal.lfilter([a], [1.0, a - 1.0], y_new, zi=self._ema_zi)
        return out

    def _wave_flags(self, y: np.ndarray, y_mean_new: np.ndarray, n_old: int) -> tuple[np.ndarray, int]:
        """Wave membership of every sample that the new samples make decidable, and its index in `y`."""
        kp, kb = self._k_peak, self._k_beat
        cs = np.concatenate(([0.0], np.cumsum(y)))
        # m: index of a newest sample with a full beat window behind it; n = m − ⌊kb/2⌋ is the sample decided.
        m = np.arange(max(n_old, kb - 1), len(y))
        ma_beat = (cs[m + 1] - cs[m + 1 - kb]) / kb
        n = m - kb // 2
        p_end = n + kp // 2
        ma_peak = (cs[p_end + 1] - cs[p_end + 1 - kp]) / kp
        thr = ma_beat + BEAT_OFFSET * y_mean_new[m - n_old]
        return ma_peak > thr, int(n[0]) if len(n) else 0

    def _segment(self, waves: np.ndarray, x: np.ndarray, t: np.ndarray, t_known: np.ndarray) -> list[Beat]:
        beats: list[Beat] = []
        edges = np.flatnonzero(np.diff(np.concatenate(([self._wave_len > 0], waves)).astype(np.int8)))
        start = 0
        for e in (*edges.tolist(), len(waves)):
            if start < e and waves[start]:
                self._wave_x.append(x[start:e])
                self._wave_t.append(t[start:e])
                self._wave_len += e - start
            elif start < e and self._wave_len:
                beat = self._close_wave(int(t_known[start]))
                if beat is not None:
                    beats.append(beat)
            start = e
        if self._wave_len > self._max_wave:
            self._drop_wave()
        return beats

    def _close_wave(self, known_ns: int) -> Beat | None:
        long_enough = self._wave_len >= self._k_peak
        wx, wt = np.concatenate(self._wave_x), np.concatenate(self._wave_t)
        self._drop_wave()
        if not long_enough:
            return None
        loc, props = signal.find_peaks(wx, prominence=(None, None))
        if len(loc) == 0:
            return None
        i = int(loc[np.argmax(props["prominences"])])
        t_peak, height = refine_peak(wt, wx, i)
        if self._last_beat_ns is not None and t_peak - self._last_beat_ns <= self._min_delay_ns:
            return None
        self._last_beat_ns = t_peak
        return Beat(t_ns=t_peak, height=height, detected_t_ns=known_ns)

    def _drop_wave(self) -> None:
        self._wave_x, self._wave_t, self._wave_len = [], [], 0


def refine_peak(t: np.ndarray, x: np.ndarray, i: int) -> tuple[int, float]:
    """Peak time and height from a parabola through samples i−1, i, i+1 (i is an interior local maximum).

    At 55 Hz a sample is 18 ms: whole-sample peak times would add ~13 ms of RMSSD-sized jitter to the RR series.
    """
    a, b, c = x[i - 1], x[i], x[i + 1]
    curvature = a - 2.0 * b + c
    if curvature >= 0.0:
        return int(t[i]), float(b)
    delta = 0.5 * (a - c) / curvature
    step = (t[i + 1] - t[i]) if delta > 0 else (t[i] - t[i - 1])
    return int(t[i] + round(delta * step)), float(b - 0.25 * (a - c) * delta)
