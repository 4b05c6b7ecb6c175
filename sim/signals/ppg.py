"""Simulated forearm PPG as a Polar Verity Sense streams it: 4 channels (3 green + ambient) of raw 22-bit counts.

Light reaching the photodiodes is a DC level minus a pulse per heartbeat (blood absorbs green light), with
respiratory baseline wander and amplitude modulation, slow drift, sensor noise, and motion artefacts scaled by an
external motion intensity. Heartbeats come from an RR-interval process: mean RR from the heart rate, respiratory
sinus arrhythmia at the breathing rate, and LF-like (correlated) and HF-like (beat-to-beat) variability scaled by
`hrv_scale`. Stress is expressed by the caller as a higher heart rate and a lower `hrv_scale` (`cardiac_drive`).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

NS_PER_S = 1_000_000_000
VERITY_PPG_RATES_HZ = (28.0, 44.0, 55.0, 135.0, 176.0)
# 22-bit signed samples (REFERENCE.md §Polar rates): the ADC saturates at ±2²¹.
FULL_SCALE = 2**21 - 1
PPG_FAULTS = ("flatline", "clipping", "dropout")

# Pulse shape (s after beat onset): a systolic wave and a smaller dicrotic wave.
SYSTOLIC_S, SYSTOLIC_WIDTH_S = 0.15, 0.045
DICROTIC_S, DICROTIC_WIDTH_S, DICROTIC_GAIN = 0.40, 0.08, 0.35
PULSE_SUPPORT_S = 1.0
RR_CLAMP_MS = (330.0, 1800.0)
# Variability at hrv_scale = 1, as fractions of the mean RR: RSA amplitude, LF (AR(1), τ = 4 s) and HF sd.
# At 70 bpm this gives an RMSSD of roughly 35 ms, a typical resting value.
RSA_REL, LF_REL, HF_REL, LF_TAU_S = 0.035, 0.03, 0.015, 4.0
_BACK = np.arange(int(np.ceil(PULSE_SUPPORT_S / (RR_CLAMP_MS[0] / 1e3))) + 1)  # beats back from the last onset
# Motion artefacts: band-limited noise, at motion = 1 about three pulse amplitudes (sd).
ARTEFACT_BAND_HZ, ARTEFACT_GAIN = (0.3, 4.0), 3.0


def cardiac_drive(stress: float, base_hr_bpm: float = 70.0) -> tuple[float, float]:
    """Heart rate and HRV scale for a stress level in [0, 1]: stress raises HR (up to +35 %) and lowers HRV."""
    s = float(np.clip(stress, 0.0, 1.0))
    return base_hr_bpm * (1.0 + 0.35 * s), 1.0 - 0.7 * s


class _BeatTrain:
    """Beat onsets (s since t0) drawn one RR at a time, far enough ahead to shape every emitted sample."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self.onsets = np.array([0.0])
        self._lf = 0.0
        self._breath_phase = float(rng.uniform(0, 2 * np.pi))
        self._phase_t = 0.0

    def breath_phase(self, t_s: float, breath_hz: float) -> float:
        self._breath_phase += 2 * np.pi * breath_hz * (t_s - self._phase_t)
        self._phase_t = t_s
        return self._breath_phase

    def extend_to(self, t_s: float, hr_bpm: float, hrv_scale: float, breath_hz: float) -> None:
        while self.onsets[-1] <= t_s:
            self.onsets = np.append(self.onsets, self.onsets[-1] + self._next_rr_ms(hr_bpm, hrv_scale, breath_hz) / 1e3)

    def _next_rr_ms(self, hr_bpm: float, hrv_scale: float, breath_hz: float) -> float:
        rr = 60_000.0 / hr_bpm
        t = self.onsets[-1]
        rsa = RSA_REL * rr * np.sin(self.breath_phase(t, breath_hz))
        rho = np.exp(-rr / 1e3 / LF_TAU_S)
        self._lf = rho * self._lf + np.sqrt(1 - rho**2) * LF_REL * rr * self._rng.standard_normal()
        hf = HF_REL * rr * self._rng.standard_normal()
        return float(np.clip(rr + hrv_scale * (rsa + self._lf + hf), *RR_CLAMP_MS))

    def pulse(self, t_s: np.ndarray) -> np.ndarray:
        """Sum of the pulse kernels of the beats that shape each time."""
        last = np.searchsorted(self.onsets, t_s, side="right") - 1
        idx = last[:, None] - _BACK  # the beats that can still shape each time (idx < 0: none)
        tau = t_s[:, None] - self.onsets[np.maximum(idx, 0)]
        kernel = np.exp(-0.5 * ((tau - SYSTOLIC_S) / SYSTOLIC_WIDTH_S) ** 2) + DICROTIC_GAIN * np.exp(
            -0.5 * ((tau - DICROTIC_S) / DICROTIC_WIDTH_S) ** 2
        )
        return np.where(idx >= 0, kernel, 0.0).sum(axis=1)

    def forget_before(self, t_s: float) -> None:
        """Keep memory bounded: onsets older than the pulse support no longer shape anything."""
        keep = self.onsets >= t_s - 2 * PULSE_SUPPORT_S
        keep[-2:] = True
        self.onsets = self.onsets[keep]


class PpgSynth:
    """Streaming Verity-like PPG. `step` continues seamlessly from the previous call.

    Samples sit on the grid t0 + round(k·10⁹/rate). Faults: "flatline" repeats the last sample, "clipping" raises
    the gain until the ADC saturates, "dropout" emits nothing (time and the heart go on).
    """

    def __init__(
        self,
        rate_hz: float,
        rng: np.random.Generator,
        *,
        t0_ns: int = 0,
        dc_counts: tuple[float, float, float] = (1.05e6, 1.10e6, 1.00e6),
        ambient_counts: float = 2.0e4,
        perfusion: float = 0.01,
        breath_bpm: float = 15.0,
    ) -> None:
        if rate_hz not in VERITY_PPG_RATES_HZ:
            raise ValueError(f"PPG rate {rate_hz} Hz is not a Verity rate; choose one of {VERITY_PPG_RATES_HZ}")
        self.rate_hz = float(rate_hz)
        self.perfusion = float(perfusion)
        self.breath_bpm = float(breath_bpm)
        self._rng = rng
        self._t0 = int(t0_ns)
        self._k = 0
        self._dc = np.asarray(dc_counts, dtype=np.float64)
        self._ambient = float(ambient_counts)
        self._beats = _BeatTrain(rng)
        self._gt_peaks: list[int] = []
        self._last = np.rint(np.append(self._dc + self._ambient, self._ambient)).astype(np.int32)
        b, a = signal.butter(2, ARTEFACT_BAND_HZ, btype="bandpass", fs=rate_hz)
        self._artefact_ba = (b, a)
        self._artefact_zi = [0.0] * (len(a) - 1)
        self._drift = 0.0
        self._peaks_until = -np.inf

    def step(
        self,
        t_end_ns: int,
        hr_bpm: float,
        hrv_scale: float = 1.0,
        motion: float = 0.0,
        *,
        breath_bpm: float | None = None,
        perfusion: float | None = None,
        fault: str | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Samples with timestamps up to t_end_ns: (t_ns (n,) int64, counts (n, 4) int32: green 0–2, ambient)."""
        if fault is not None and fault not in PPG_FAULTS:
            raise ValueError(f"unknown PPG fault {fault!r}; choose one of {PPG_FAULTS} or None")
        if not 20.0 <= hr_bpm <= 240.0 or hrv_scale < 0.0:
            raise ValueError(f"need heart rate in 20–240 bpm and hrv_scale ≥ 0, got {hr_bpm}, {hrv_scale}")
        self.breath_bpm = self.breath_bpm if breath_bpm is None else float(breath_bpm)
        self.perfusion = self.perfusion if perfusion is None else float(perfusion)
        k_end = int(np.floor((int(t_end_ns) - self._t0) * self.rate_hz / NS_PER_S))
        k = np.arange(self._k, max(self._k, k_end + 1))
        self._k += len(k)
        t_ns = self._t0 + np.rint(k * (NS_PER_S / self.rate_hz)).astype(np.int64)
        t_s = (t_ns - self._t0) / NS_PER_S
        if len(k) == 0:
            return t_ns, np.zeros((0, 4), np.int32)
        counts = self._render(t_s, hr_bpm, hrv_scale, motion)
        self._note_peaks(t_s)
        if fault == "dropout":
            return t_ns[:0], counts[:0]
        if fault == "flatline":
            counts = np.tile(self._last, (len(k), 1))
        elif fault == "clipping":
            counts = self._saturate(counts)
        self._last = counts[-1].copy()
        return t_ns, counts

    def pop_beats(self) -> np.ndarray:
        """Ground-truth systolic peak times (ns) up to the last sample generated, since the previous call."""
        out = np.asarray(self._gt_peaks, dtype=np.int64)
        self._gt_peaks = []
        return out

    def _render(self, t_s: np.ndarray, hr_bpm: float, hrv_scale: float, motion: float) -> np.ndarray:
        breath_hz = self.breath_bpm / 60.0
        self._beats.extend_to(float(t_s[-1]), hr_bpm, hrv_scale, breath_hz)
        phase = self._beats.breath_phase(float(t_s[0]), breath_hz) + 2 * np.pi * breath_hz * (t_s - t_s[0])
        pulse = self._beats.pulse(t_s) * (1.0 + 0.05 * np.sin(phase))
        wander = 0.002 * np.sin(phase) + self._drift_series(len(t_s))
        artefact = self._artefact_series(len(t_s)) * max(0.0, float(motion))
        ac = self.perfusion * self._dc
        ambient = self._ambient * (1.0 + 0.01 * self._rng.standard_normal(len(t_s)))
        green = (
            self._dc * (1.0 + wander[:, None])
            - ac * pulse[:, None]
            + ambient[:, None]
            + ARTEFACT_GAIN * ac * artefact[:, None] * np.array([1.0, 0.9, 1.1])
            + 0.01 * ac * self._rng.standard_normal((len(t_s), 3))
        )
        amb = ambient + 0.2 * ac.mean() * artefact
        raw = np.column_stack((green, amb))
        return np.clip(np.rint(raw), -FULL_SCALE - 1, FULL_SCALE).astype(np.int32)

    def _drift_series(self, n: int) -> np.ndarray:
        """Slow baseline drift: an AR(1) with a 20 s time constant and 0.3 % standard deviation."""
        rho = np.exp(-1.0 / (20.0 * self.rate_hz))
        e = self._rng.standard_normal(n) * 0.003 * np.sqrt(1 - rho**2)
        out, y = [], self._drift
        for x in e.tolist():  # a handful of samples per step: a loop beats lfilter's set-up
            y = rho * y + x
            out.append(y)
        self._drift = y
        return np.array(out)

    def _artefact_series(self, n: int) -> np.ndarray:
        """Band-limited (0.3–4 Hz) noise of about unit sd: the shape of motion artefacts, continuous across calls."""
        b, a = self._artefact_ba
        # White noise of variance (fs/2)/bandwidth leaves about unit variance in the pass band at any rate.
        e = self._rng.standard_normal(n) * np.sqrt(self.rate_hz / 2.0 / (ARTEFACT_BAND_HZ[1] - ARTEFACT_BAND_HZ[0]))
        return self._filter(b, a, e)

    def _filter(self, b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
        """`signal.lfilter(b, a, x, zi)` (direct form II transposed, a[0] = 1) carrying its state across calls,
        as a plain loop: a step has only a handful of samples."""
        bs, as_, z = b.tolist(), a.tolist(), self._artefact_zi
        m = len(z)
        out = []
        for xi in x.tolist():
            y = bs[0] * xi + z[0]
            for k in range(m - 1):
                z[k] = bs[k + 1] * xi - as_[k + 1] * y + z[k + 1]
            z[m - 1] = bs[m] * xi - as_[m] * y
            out.append(y)
        return np.array(out)

    def _saturate(self, counts: np.ndarray) -> np.ndarray:
        """An over-driven front end: the gain puts the least-absorbing 40 % of each pulse's swing on the rail."""
        ac = self.perfusion * self._dc
        gain = FULL_SCALE / (self._dc + self._ambient - 0.4 * ac)
        green = np.minimum(np.rint(counts[:, :3] * gain), FULL_SCALE)
        return np.column_stack((green, counts[:, 3])).astype(np.int32)

    def _note_peaks(self, t_s: np.ndarray) -> None:
        peaks = self._beats.onsets + SYSTOLIC_S
        new = peaks[(peaks > self._peaks_until) & (peaks <= t_s[-1])]
        self._peaks_until = float(t_s[-1])
        self._gt_peaks.extend((self._t0 + np.rint(new * NS_PER_S)).astype(np.int64).tolist())
        if len(self._gt_peaks) > 100_000:
            del self._gt_peaks[:-100_000]
        self._beats.forget_before(float(t_s[0]))
