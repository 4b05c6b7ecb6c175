"""Minimum-jerk segments (Flash & Hogan): x(s) = x0 + (x1 − x0)(10s³ − 15s⁴ + 6s⁵), s = (t − t0)/T.

Velocity and acceleration are zero at both ends, so chained segments are smooth; a pause is a segment whose
start equals its end. `Track` evaluates a chain at increasing times in O(1) per sample.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np


@dataclass(frozen=True, slots=True)
class MinJerkSegment:
    """A move from `start` to `end` (same-shaped arrays) over [t0_s, t0_s + duration_s]; `label` names the
    motion phase (e.g. "approach", "descend", "close")."""

    t0_s: float
    duration_s: float
    start: np.ndarray
    end: np.ndarray
    label: str = ""

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError(f"segment '{self.label}' needs a positive duration, got {self.duration_s} s")
        if np.shape(self.start) != np.shape(self.end):
            raise ValueError(f"segment '{self.label}' start and end differ in shape")

    @property
    def t1_s(self) -> float:
        return self.t0_s + self.duration_s

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at `t_s` (held outside the segment)."""
        s = min(max((t_s - self.t0_s) / self.duration_s, 0.0), 1.0)
        s2 = s * s
        blend = s2 * s * (10.0 + s * (-15.0 + 6.0 * s))
        rate = 30.0 * s2 * (1.0 - s) ** 2 / self.duration_s
        delta = self.end - self.start
        return self.start + blend * delta, rate * delta


class Track:
    """Contiguous segments; before the first the start is held, after the last the end."""

    def __init__(self, segments: Sequence[MinJerkSegment]) -> None:
        if not segments:
            raise ValueError("a track needs at least one segment")
        for a, b in pairwise(segments):
            if abs(b.t0_s - a.t1_s) > 1e-9 or not np.allclose(a.end, b.start):
                raise ValueError(f"segment '{b.label}' does not continue '{a.label}' in time and position")
        self.segments = list(segments)
        self._starts = [seg.t0_s for seg in self.segments]

    @property
    def t_end_s(self) -> float:
        return self.segments[-1].t1_s

    @property
    def end(self) -> np.ndarray:
        return self.segments[-1].end

    def segment_at(self, t_s: float) -> MinJerkSegment:
        return self.segments[max(bisect.bisect_right(self._starts, t_s) - 1, 0)]

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, str]:
        """Position, velocity and phase label at `t_s`."""
        seg = self.segment_at(t_s)
        x, v = seg.at(t_s)
        return x, v, seg.label
