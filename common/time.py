"""Event-time helpers and the device-clock → host-clock offset estimator.

Every wire message carries `t_ns`: integer nanoseconds since the UTC epoch. Device clocks (a Polar sensor's
clock, for example, which restarts from a fixed date after a battery loss) are mapped to that clock by
`OffsetEstimator`.
"""

from __future__ import annotations

import time
from collections import deque

NS_PER_S = 1_000_000_000
NS_PER_MS = 1_000_000

# Polar PMD timestamps count from 2000-01-01T00:00:00Z (REFERENCE.md §Polar).
POLAR_EPOCH_OFFSET_NS = 946_684_800 * NS_PER_S


def wall_ns() -> int:
    """Host wall-clock time, ns since the UTC epoch. Only node shells call this; cores take time as input."""
    return time.time_ns()


def s_to_ns(seconds: float) -> int:
    return round(seconds * NS_PER_S)


def ns_to_s(t_ns: int) -> float:
    return t_ns / NS_PER_S


class OffsetEstimator:
    """Estimates `host − device` clock offset from (device time, host arrival time) pairs.

    Transport delay only ever adds to the arrival time, so the smallest observed offset over a sliding
    window is the robust estimate (jitter lands above it). A device clock jump (reset, re-sync) shows as
    `jump_confirm` consecutive observations further than `jump_threshold_ns` from the estimate; the window
    is then restarted at the new offset and `jumps` counts it.
    """

    def __init__(self, window: int = 256, jump_threshold_ns: int = 500 * NS_PER_MS, jump_confirm: int = 3):
        if window < 1:
            raise ValueError(f"offset window must be >= 1 observation, got {window}")
        if jump_threshold_ns <= 0:
            raise ValueError(f"jump threshold must be > 0 ns, got {jump_threshold_ns}")
        self._window: deque[int] = deque(maxlen=window)
        self._jump_threshold_ns = jump_threshold_ns
        self._jump_confirm = max(1, jump_confirm)
        self._suspects: list[int] = []
        self._offset_ns: int | None = None
        self.jumps = 0

    @property
    def offset_ns(self) -> int | None:
        """Current estimate of host − device in ns, or None before the first observation."""
        return self._offset_ns

    def update(self, device_ns: int, host_ns: int) -> int:
        """Adds one observation (device timestamp, host arrival time) and returns the offset estimate."""
        raw = int(host_ns) - int(device_ns)
        if self._offset_ns is not None and abs(raw - self._offset_ns) > self._jump_threshold_ns:
            self._suspects.append(raw)
            if len(self._suspects) < self._jump_confirm:
                return self._offset_ns
            self._window.clear()
            self._window.extend(self._suspects)
            self._suspects.clear()
            self.jumps += 1
        else:
            self._suspects.clear()
            self._window.append(raw)
        self._offset_ns = min(self._window)
        return self._offset_ns

    def to_host(self, device_ns: int) -> int:
        """Maps a device timestamp to host time (ns since the UTC epoch)."""
        if self._offset_ns is None:
            raise RuntimeError("offset estimator has no observation yet: call update() first")
        return int(device_ns) + self._offset_ns

    def reset(self) -> None:
        self._window.clear()
        self._suspects.clear()
        self._offset_ns = None


class Clock:
    """Event-time source. Live services use RealClock; batch runs and tests a VirtualClock."""

    def now_ns(self) -> int:
        raise NotImplementedError


class RealClock(Clock):
    def now_ns(self) -> int:
        return time.time_ns()


class VirtualClock(Clock):
    """A clock that only moves when told to (by the in-process bus's scheduler)."""

    def __init__(self, start_ns: int = 1_700_000_000 * NS_PER_S):
        self._t = int(start_ns)

    def now_ns(self) -> int:
        return self._t

    def advance_to(self, t_ns: int) -> None:
        if t_ns < self._t:
            raise ValueError(f"virtual time cannot go back: {t_ns} < {self._t}")
        self._t = int(t_ns)
