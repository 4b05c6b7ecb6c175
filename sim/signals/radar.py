"""Simulated HLK-LD6002 60 GHz radar vitals: breath rate, heart rate, target distance and presence.

Each report type refreshes about once a second on its own schedule (REFERENCE.md §HLK-LD6002). The module's
estimates lag the true rates (it averages over several breaths) and carry noise; outside its specified ranges
(breath 9–48 bpm, heart 60–150 bpm, distance 0.4–1.5 m), without a person, or on a random dropout it reports
0 ("no reading"); the distance report then has its valid flag cleared. Fault "silent": no reports at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NS_PER_S = 1_000_000_000
BREATH_RANGE_BPM = (9.0, 48.0)
HEART_RANGE_BPM = (60.0, 150.0)
DISTANCE_RANGE_M = (0.4, 1.5)
RADAR_KINDS = ("breath", "heart", "distance", "presence")
RADAR_FAULTS = ("silent",)
# The module's estimate follows the truth with this time constant.
ESTIMATE_TAU_S = 4.0


@dataclass(frozen=True, slots=True)
class RadarReading:
    """One report: breath/heart in bpm (0 = no reading), distance in cm with its valid flag, presence 1/0."""

    t_ns: int
    kind: str
    value: float
    valid: bool = True


class RadarSynth:
    """Streaming LD6002 reports; `step` continues from the previous call."""

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        t0_ns: int = 0,
        refresh_s: float = 1.0,
        breath_noise_bpm: float = 0.5,
        heart_noise_bpm: float = 2.0,
        distance_noise_m: float = 0.01,
        dropout_prob: float = 0.05,
    ) -> None:
        if refresh_s <= 0 or not 0.0 <= dropout_prob < 1.0:
            raise ValueError(f"refresh_s must be > 0 and dropout_prob in [0, 1), got {refresh_s}, {dropout_prob}")
        self._rng = rng
        self._refresh_ns = int(refresh_s * NS_PER_S)
        self._noise = {"breath": breath_noise_bpm, "heart": heart_noise_bpm}
        self._distance_noise_m = distance_noise_m
        self._dropout = dropout_prob
        # Each report type starts at its own phase within the first refresh period.
        self._next = {k: int(t0_ns) + int(rng.uniform(0, self._refresh_ns)) for k in RADAR_KINDS}
        self._estimate: dict[str, float | None] = {"breath": None, "heart": None}
        self._estimate_t: dict[str, int] = {}

    def step(
        self,
        t_end_ns: int,
        breath_bpm: float,
        heart_bpm: float,
        *,
        distance_m: float = 1.0,
        present: bool = True,
        fault: str | None = None,
    ) -> list[RadarReading]:
        """Reports due up to t_end_ns, in time order."""
        if fault is not None and fault not in RADAR_FAULTS:
            raise ValueError(f"unknown radar fault {fault!r}; choose one of {RADAR_FAULTS} or None")
        out: list[RadarReading] = []
        for kind in RADAR_KINDS:
            while self._next[kind] <= t_end_ns:
                t = self._next[kind]
                jitter = int(self._rng.normal(0.0, 0.02) * NS_PER_S)
                self._next[kind] = t + max(self._refresh_ns // 2, self._refresh_ns + jitter)
                reading = self._report(kind, t, breath_bpm, heart_bpm, distance_m, present)
                if fault != "silent":
                    out.append(reading)
        out.sort(key=lambda r: (r.t_ns, RADAR_KINDS.index(r.kind)))
        return out

    def _report(self, kind: str, t: int, breath: float, heart: float, distance_m: float, present: bool) -> RadarReading:
        in_view = present and DISTANCE_RANGE_M[0] <= distance_m <= DISTANCE_RANGE_M[1]
        if kind == "presence":
            return RadarReading(t, kind, 1.0 if present else 0.0)
        if kind == "distance":
            measured = distance_m + self._rng.normal(0.0, self._distance_noise_m)
            if not in_view:
                return RadarReading(t, kind, 0.0, valid=False)
            return RadarReading(t, kind, round(100.0 * measured, 1))
        truth, limits = (breath, BREATH_RANGE_BPM) if kind == "breath" else (heart, HEART_RANGE_BPM)
        estimate = self._track(kind, t, truth) + self._rng.normal(0.0, self._noise[kind])
        dropped = self._rng.random() < self._dropout
        if not in_view or dropped or not limits[0] <= estimate <= limits[1]:
            return RadarReading(t, kind, 0.0)
        return RadarReading(t, kind, round(float(estimate), 2))

    def _track(self, kind: str, t: int, truth: float) -> float:
        """First-order lag toward the true rate: the module averages over several cycles."""
        prev = self._estimate[kind]
        if prev is None:
            value = float(truth)
        else:
            dt = (t - self._estimate_t[kind]) / NS_PER_S
            value = truth + (prev - truth) * float(np.exp(-dt / ESTIMATE_TAU_S))
        self._estimate[kind], self._estimate_t[kind] = value, t
        return value
