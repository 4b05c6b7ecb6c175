"""The affect timeline: the last `window_s` of estimates as compact points, each numbered for delta updates.

A point is `[seq, t_ms, p_adverse, available, *p_states(7), *r_categories(3)]`; seq grows by one per point
and `epoch` changes when the timeline is cleared (a replay restarted), so a client that holds points of an
older epoch asks for all of them again.
"""

from __future__ import annotations

from collections import deque

from common.labels import AFFECT_CATEGORIES, AFFECT_STATES
from common.messages import AffectEstimate

Point = tuple[float, ...]
MAX_POINTS = 6000  # 10 min at 10 Hz: bounds memory whatever the estimate rate or window


def _rounded(values: list[float], n: int) -> list[float]:
    # the page draws at most a few hundred pixels per unit: four decimals keep the JSON small
    if len(values) != n:
        return [0.0] * n
    return [round(float(v), 4) for v in values]


class AffectTimeline:
    """Points within `window_s` of the newest estimate, oldest first."""

    def __init__(self, window_s: float):
        self.window_ms = window_s * 1e3
        self.epoch = 0
        self._seq = 0
        self._points: deque[Point] = deque(maxlen=MAX_POINTS)

    def add(self, est: AffectEstimate) -> Point:
        self._seq += 1
        t_ms = est.t_ns / 1e6
        point: Point = (
            self._seq,
            t_ms,
            round(float(est.p_adverse), 4),
            1.0 if est.available else 0.0,
            *_rounded(est.p_states, len(AFFECT_STATES)),
            *_rounded(est.r_categories, len(AFFECT_CATEGORIES)),
        )
        self._points.append(point)
        while self._points and self._points[0][1] < t_ms - self.window_ms:
            self._points.popleft()
        return point

    def clear(self) -> None:
        self._points.clear()
        self.epoch += 1

    def snapshot(self) -> tuple[Point, ...]:
        return tuple(self._points)

    def __len__(self) -> int:
        return len(self._points)
