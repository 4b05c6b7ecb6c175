"""RR intervals from detected beats, their plausibility and outlier screening, and time-domain HRV.

REFERENCE.md §Physiology, NeuroKit conventions: RR in ms, d = diff(RR); SDNN = std(RR, ddof=1);
RMSSD = sqrt(mean(d²)); pNN50 = 100·#(|d| > 50 ms)/(len(d) + 1).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from services.estimator.ppg import NS_PER_S, TimedRing

RR_PLAUSIBLE_MS = (300.0, 2000.0)
OUTLIER_REL = 0.20
MEDIAN_OF = 9
# The median needs this many plausible RR: the first RR of a chain with no reference wait (unscreened, not yet
# counted) until it has them, then are screened against it, retroactively.
MIN_HISTORY = 3
MIN_RR_FOR_MEAN = 3
MIN_DIFFS = 2
# A beat becomes known at most one wave (≤ 2 s) plus the centring delay after its peak.
MAX_LAG_NS = 3 * NS_PER_S

ACCEPTED, OUTLIER, IMPLAUSIBLE = 0.0, 1.0, 2.0


@dataclass(frozen=True, slots=True)
class HrvStats:
    """Time-domain HRV over a window; NaN where too few intervals (the caller masks them)."""

    hr_mean_bpm: float
    rmssd_ms: float
    sdnn_ms: float
    pnn50: float
    rr_outlier_frac: float


class RRTracker:
    """Turns beat times into screened RR intervals and keeps those of the last window.

    An RR outside 300–2000 ms is implausible; a plausible RR deviating > 20 % from the median of the last 9
    plausible RR is an outlier. The median runs over plausible RR, outliers included, so that a sustained change in
    heart rate takes over the reference after about five beats instead of being rejected for ever.

    A gap breaks the chain of beats but keeps the reference (a heart rate does not jump over a dropped second);
    at the start, or after `reset(reference=False)` (a re-tuned detector), the first RR wait until MIN_HISTORY
    plausible ones give a median, and are screened against it then: a missed beat among them is an outlier as it
    would be later in the chain. They become known when they are screened.
    """

    def __init__(self, window_s: float) -> None:
        # Rows keyed by the time the RR became known; values: end-beat time relative to it (ms), RR (ms),
        # status, and whether it directly follows the previous accepted RR (successive differences need that).
        capacity = int(np.ceil(window_s / 0.3)) + 8
        self._rows = TimedRing(capacity, 4)
        self._history: deque[float] = deque(maxlen=MEDIAN_OF)
        self._waiting: list[tuple[int, float]] = []  # (end-beat time, RR ms) of RR awaiting a reference
        self._last_beat_ns: int | None = None
        self._prev_accepted = False

    def reset(self, reference: bool = True) -> None:
        """Break the beat sequence (a gap): the next beat starts a new RR chain; stored intervals stay, and so
        does the screening reference unless `reference` is False (the detector was re-tuned)."""
        self._last_beat_ns = None
        self._prev_accepted = False
        if not reference:
            self._history.clear()
        self._waiting.clear()  # too few to screen: a chain of one or two RR before a gap is not used

    def clear(self) -> None:
        """Forget everything, stored intervals included (the clock was reset)."""
        self.reset(reference=False)
        self._rows.clear()

    def add_beat(self, t_ns: int, known_ns: int) -> None:
        prev, self._last_beat_ns = self._last_beat_ns, t_ns
        if prev is None:
            return
        rr = (t_ns - prev) / 1e6
        if len(self._history) >= MIN_HISTORY and not self._waiting:
            self._store(t_ns, known_ns, rr, self._classify(rr))
            return
        self._waiting.append((t_ns, rr))
        if RR_PLAUSIBLE_MS[0] <= rr <= RR_PLAUSIBLE_MS[1]:
            self._history.append(rr)
        if len(self._history) >= MIN_HISTORY:  # a reference at last: screen the waiting RR against it
            reference = float(np.median(self._history))
            for end_ns, rr_ms in self._waiting:
                self._store(end_ns, known_ns, rr_ms, self._status(rr_ms, reference))
            self._waiting.clear()

    def _store(self, end_ns: int, known_ns: int, rr_ms: float, status: float) -> None:
        contiguous = status == ACCEPTED and self._prev_accepted
        self._prev_accepted = status == ACCEPTED
        row = np.array([[(end_ns - known_ns) / 1e6, rr_ms, status, float(contiguous)]])
        self._rows.extend(np.array([known_ns], np.int64), row)

    def _classify(self, rr_ms: float) -> float:
        """The status of an RR against the median of the plausible RR before it (which it then joins)."""
        if not RR_PLAUSIBLE_MS[0] <= rr_ms <= RR_PLAUSIBLE_MS[1]:
            return IMPLAUSIBLE
        reference = float(np.median(self._history))
        self._history.append(rr_ms)
        return self._status(rr_ms, reference)

    @staticmethod
    def _status(rr_ms: float, reference: float) -> float:
        if not RR_PLAUSIBLE_MS[0] <= rr_ms <= RR_PLAUSIBLE_MS[1]:
            return IMPLAUSIBLE
        return OUTLIER if abs(rr_ms - reference) > OUTLIER_REL * reference else ACCEPTED

    def stats(self, t_ns: int, window_s: float) -> HrvStats:
        """HRV of the RR whose both beats lie within (t − window, t] and were known by t."""
        w_ns = int(window_s * NS_PER_S)
        known, v = self._rows.window(t_ns - w_ns - MAX_LAG_NS, t_ns)
        start_ns = known + ((v[:, 0] - v[:, 1]) * 1e6).astype(np.int64)
        v = v[start_ns > t_ns - w_ns]
        return hrv_time(v[:, 1], v[:, 2], v[:, 3].astype(bool))


def hrv_time(rr_ms: np.ndarray, status: np.ndarray, contiguous: np.ndarray) -> HrvStats:
    """Mean HR, RMSSD, SDNN, pNN50 over accepted RR, and the share of RR rejected."""
    nan = float("nan")
    n_all = len(rr_ms)
    outlier_frac = float(np.mean(status != ACCEPTED)) if n_all else nan
    ok = status == ACCEPTED
    rr = rr_ms[ok]
    if len(rr) < MIN_RR_FOR_MEAN:
        return HrvStats(nan, nan, nan, nan, outlier_frac)
    mean_nn = float(np.mean(rr))
    sdnn = float(np.std(rr, ddof=1))
    # Successive differences only between accepted RR that share a beat; a rejected RR between two breaks the pair.
    d = np.diff(rr)[contiguous[ok][1:]]
    if len(d) < MIN_DIFFS:
        return HrvStats(60_000.0 / mean_nn, nan, sdnn, nan, outlier_frac)
    rmssd = float(np.sqrt(np.mean(d**2)))
    pnn50 = 100.0 * float(np.sum(np.abs(d) > 50.0)) / (len(d) + 1)
    return HrvStats(60_000.0 / mean_nn, rmssd, sdnn, pnn50, outlier_frac)
