"""Causal forearm-motion features from one Polar Verity Sense IMU (ACC mG, GYRO deg/s, MAG Gauss).

One extractor per forearm; left and right use the same class and the same feature list, so the fusion's motion
encoder can share its weights between sides. A feature that cannot be computed has mask False and value 0.0.

  <sensor>_mag_mean/std   mean and std of the vector magnitude (ACC includes gravity: ≈ 1000 mG at rest)
  <sensor>_<axis>_std     per-axis std in the sensor frame
  jerk_rms_mg_per_s       RMS magnitude of d(ACC)/dt over sample pairs not split by a gap
  tremor_power_mg2        4–12 Hz ACC power summed over axes (Hann periodogram of the detrended window);
  tremor_rel              its share of the power above 0.5 Hz. Both need ≥ 80 % coverage and no gap > 2.5 samples
  activity                share of samples in motion: ACC ≥ 50 mG from its window mean, or GYRO ≥ 20 deg/s
                          (the larger of the two over the sensors present)
  <sensor>_coverage       samples received / expected (rate · window), at most 1; always available
Statistics need ≥ 25 % of a sensor's expected samples.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from services.estimator.ppg import NS_PER_S, FeatureRow, TimedRing

MOTION_FEATURE_NAMES: tuple[str, ...] = (
    "acc_mag_mean_mg",
    "acc_mag_std_mg",
    "acc_x_std_mg",
    "acc_y_std_mg",
    "acc_z_std_mg",
    "jerk_rms_mg_per_s",
    "tremor_power_mg2",
    "tremor_rel",
    "gyro_mag_mean_dps",
    "gyro_mag_std_dps",
    "gyro_x_std_dps",
    "gyro_y_std_dps",
    "gyro_z_std_dps",
    "mag_mag_mean_gauss",
    "mag_mag_std_gauss",
    "mag_x_std_gauss",
    "mag_y_std_gauss",
    "mag_z_std_gauss",
    "activity",
    "acc_coverage",
    "gyro_coverage",
    "mag_coverage",
)

DEFAULT_RATES_HZ: Mapping[str, float] = {"acc": 52.0, "gyro": 52.0, "mag": 50.0}
TREMOR_BAND_HZ = (4.0, 12.0)
# Relative tremor power is taken against everything above slow voluntary drift.
TOTAL_BAND_LOW_HZ = 0.5
# Moving: the acceleration departs this far from the window's mean vector, or the forearm turns this fast.
ACTIVE_ACC_MG = 50.0
ACTIVE_GYRO_DPS = 20.0
# Statistics need this share of the expected samples; the spectrum needs a nearly complete, gap-free window.
MIN_STATS_COVERAGE = 0.25
MIN_SPECTRUM_COVERAGE = 0.8
MAX_SPECTRUM_GAP_SAMPLES = 2.5
RING_HEADROOM = 1.5


@dataclass(frozen=True, slots=True)
class MotionFeatures:
    """Motion features of one forearm at one time: `values` (float32) and `mask` (bool), ordered as `names`."""

    values: np.ndarray
    mask: np.ndarray
    names: tuple[str, ...] = MOTION_FEATURE_NAMES

    def as_dict(self) -> dict[str, float | None]:
        """Name → value, None where masked."""
        return {n: (float(v) if m else None) for n, v, m in zip(self.names, self.values, self.mask, strict=True)}


@dataclass(slots=True)
class MotionCounts:
    """Accepted and dropped samples per sensor."""

    samples: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DEFAULT_RATES_HZ, 0))
    late_dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DEFAULT_RATES_HZ, 0))
    nonfinite_dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DEFAULT_RATES_HZ, 0))
    batches_refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DEFAULT_RATES_HZ, 0))
    rate_changes: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DEFAULT_RATES_HZ, 0))


class MotionExtractor:
    """Sliding-window (default 2 s) IMU features of one forearm, from samples up to the query time."""

    def __init__(self, window_s: float = 2.0, *, rates_hz: Mapping[str, float] | None = None) -> None:
        rates = dict(DEFAULT_RATES_HZ if rates_hz is None else rates_hz)
        if set(rates) != set(DEFAULT_RATES_HZ) or min(rates.values()) <= 0 or window_s <= 0:
            raise ValueError(f"need window_s > 0 and positive rates for acc, gyro, mag; got {window_s}, {rates}")
        self.window_s = float(window_s)
        self.rates_hz = rates
        self.counts = MotionCounts()
        self._w_ns = int(window_s * NS_PER_S)
        self._rings = {k: self._ring(r) for k, r in rates.items()}

    def _ring(self, rate_hz: float) -> TimedRing:
        return TimedRing(int(np.ceil(self.window_s * rate_hz * RING_HEADROOM)) + 16, 3)

    def push(self, kind: str, t_ns: np.ndarray, samples: np.ndarray, rate_hz: float | None = None) -> int:
        """Add (n, 3) samples of "acc" (mG), "gyro" (deg/s) or "mag" (Gauss); returns how many were kept.
        Non-finite rows and rows not newer than the last are dropped and counted; a batch whose timestamps are
        not increasing is refused and counted. `rate_hz`, the rate the sensor was started at (26–416 Hz on a
        Verity), re-sizes that stream's window when it is not the one assumed: a 104 Hz stream would overflow a
        52 Hz ring, and 26 Hz would read as half covered."""
        ring = self._rings.get(kind)
        if ring is None:
            raise ValueError(f"unknown IMU stream {kind!r}; expected 'acc', 'gyro' or 'mag'")
        if rate_hz is not None and math.isfinite(rate_hz) and rate_hz > 0 and rate_hz != self.rates_hz[kind]:
            self.rates_hz[kind] = float(rate_hz)
            ring = self._rings[kind] = self._ring(rate_hz)
            self.counts.rate_changes[kind] += 1
        t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        v = np.asarray(samples, dtype=np.float64)
        if len(t) == 0 and v.size == 0:
            return 0
        if v.ndim != 2 or v.shape[1] != 3 or len(v) != len(t):
            raise ValueError(f"{kind} batch: {len(t)} timestamps and samples of shape {v.shape}; need (n, 3)")
        finite = np.isfinite(v).all(axis=1)
        self.counts.nonfinite_dropped[kind] += int(len(v) - finite.sum())
        t, v = t[finite], v[finite]
        last = ring.last_t
        if last is not None:
            fresh = t > last
            self.counts.late_dropped[kind] += int(len(t) - fresh.sum())
            t, v = t[fresh], v[fresh]
        if len(t) == 0:
            return 0
        if np.any(np.diff(t) <= 0):
            self.counts.batches_refused[kind] += 1
            return 0
        ring.extend(t, v)
        self.counts.samples[kind] += len(t)
        return len(t)

    def reset(self) -> None:
        """Forget all samples (e.g. after the device clock was re-estimated)."""
        for ring in self._rings.values():
            ring.clear()

    def features(self, t_ns: int) -> MotionFeatures:
        """Features of the window (t − window, t]."""
        t = int(t_ns)
        row = FeatureRow(MOTION_FEATURE_NAMES)
        activity: list[float] = []
        for kind, ring in self._rings.items():
            tw, v = ring.window(t - self._w_ns, t)
            expected = self.window_s * self.rates_hz[kind]
            row.set(f"{kind}_coverage", min(1.0, len(tw) / expected))
            if len(tw) < max(4.0, MIN_STATS_COVERAGE * expected):
                continue
            dev = v - np.add.reduce(v, axis=0) / len(v)  # v − v.mean(axis=0): the same sum and division
            _vector_stats(row, kind, v, dev)
            if kind != "mag":
                activity.append(_active_fraction(kind, v, dev))
            if kind == "acc":
                row.set("jerk_rms_mg_per_s", jerk_rms(tw, v, self.rates_hz[kind]))
                if _spectrum_ok(tw, expected, self.rates_hz[kind]):
                    abs_power, rel = _tremor_power(tw, dev)
                    row.set("tremor_power_mg2", abs_power)
                    row.set("tremor_rel", rel)
        if activity:
            row.set("activity", max(activity))
        return MotionFeatures(values=row.values, mask=row.mask)


_UNITS = {"acc": "mg", "gyro": "dps", "mag": "gauss"}

# The statistics below are written as the reductions numpy's mean and std perform (add.reduce, divide, subtract,
# square, add.reduce, divide, sqrt), so the values are the same bit for bit, without the Python layers around
# them: at 10 Hz per forearm those cost more than the arithmetic on a 2 s window.


def _vector_stats(row: FeatureRow, kind: str, v: np.ndarray, dev: np.ndarray) -> None:
    """Magnitude mean and std, per-axis std; `dev` is v less its mean over the window."""
    unit, n = _UNITS[kind], len(v)
    mag = np.sqrt(np.einsum("ij,ij->i", v, v))
    mag_mean = np.add.reduce(mag) / n
    mag_dev = mag - np.add.reduce(mag, keepdims=True) / n
    row.set(f"{kind}_mag_mean_{unit}", float(mag_mean))
    row.set(f"{kind}_mag_std_{unit}", math.sqrt(np.add.reduce(mag_dev * mag_dev) / n))
    for axis, s in zip("xyz", np.sqrt(np.add.reduce(dev * dev, axis=0) / n).tolist(), strict=True):
        row.set(f"{kind}_{axis}_std_{unit}", s)


def _active_fraction(kind: str, v: np.ndarray, dev: np.ndarray) -> float:
    """Share of samples in motion: ACC away from its window mean (gravity + posture), or GYRO turning."""
    if kind == "acc":
        return np.count_nonzero(np.einsum("ij,ij->i", dev, dev) > ACTIVE_ACC_MG**2) / len(v)
    return np.count_nonzero(np.einsum("ij,ij->i", v, v) > ACTIVE_GYRO_DPS**2) / len(v)


def jerk_rms(t_ns: np.ndarray, acc_mg: np.ndarray, rate_hz: float) -> float:
    """RMS magnitude of the time derivative of acceleration (mG/s), over sample pairs not split by a gap."""
    dt = (t_ns[1:] - t_ns[:-1]) / NS_PER_S
    ok = dt <= MAX_SPECTRUM_GAP_SAMPLES / rate_hz
    n_ok = np.count_nonzero(ok)
    if n_ok == 0:
        return float("nan")
    d_acc = acc_mg[1:] - acc_mg[:-1]
    jerk = d_acc / dt[:, None] if n_ok == len(ok) else d_acc[ok] / dt[ok, None]
    return math.sqrt(np.add.reduce(np.einsum("ij,ij->i", jerk, jerk)) / n_ok)


def _spectrum_ok(t_ns: np.ndarray, expected: float, rate_hz: float) -> bool:
    if len(t_ns) < MIN_SPECTRUM_COVERAGE * expected or len(t_ns) < 8:
        return False
    return int((t_ns[1:] - t_ns[:-1]).max()) <= MAX_SPECTRUM_GAP_SAMPLES * NS_PER_S / rate_hz


def tremor_power(t_ns: np.ndarray, acc_mg: np.ndarray) -> tuple[float, float]:
    """4–12 Hz power of the acceleration (mG², summed over axes, so orientation does not matter) and its share
    of the power above 0.5 Hz; one Hann-windowed periodogram of the linearly detrended window."""
    return _tremor_power(t_ns, acc_mg - acc_mg.mean(axis=0))


def _tremor_power(t_ns: np.ndarray, centred: np.ndarray) -> tuple[float, float]:
    """`tremor_power` of the acceleration less its window mean."""
    n = len(t_ns)
    fs = (n - 1) * NS_PER_S / float(t_ns[-1] - t_ns[0])
    x, xx, w, ww = _periodogram_terms(n)
    slope = (x @ centred) / xx
    detrended = centred - x[:, None] * slope  # np.outer(x, slope)
    spec = np.abs(np.fft.rfft(detrended * w[:, None], axis=0)) ** 2
    psd = spec.sum(axis=1) * 2.0 / (fs * ww)
    f = np.arange(n // 2 + 1) * (1.0 / (n * (1.0 / fs)))  # np.fft.rfftfreq(n, 1 / fs)
    df = fs / n
    band = float(psd[(f >= TREMOR_BAND_HZ[0]) & (f <= TREMOR_BAND_HZ[1])].sum() * df)
    total = float(psd[f >= TOTAL_BAND_LOW_HZ].sum() * df)
    return band, (band / total if total > 0 else float("nan"))


@functools.lru_cache(maxsize=16)
def _periodogram_terms(n: int) -> tuple[np.ndarray, float, np.ndarray, float]:
    """For an n-sample window: the centred sample index x and x·x (detrending), the Hann window w and w·w."""
    x = np.arange(n) - (n - 1) / 2.0
    w = np.hanning(n)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, float(x @ x), w, float(w @ w)
