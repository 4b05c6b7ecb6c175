"""Per-device and per-stream health counters of a Polar client (reported in the sensor hub's health message)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

_INTERVAL_SMOOTHING = 0.1


@dataclass
class StreamHealth:
    """Counters of one PMD stream. The rate comes from device timestamps, not the configured value."""

    active: bool = False
    frames: int = 0
    samples: int = 0
    gaps: int = 0
    rate_hz: float | None = None
    _interval_ns: float | None = field(default=None, repr=False)

    def observe(self, sample_count: int, frame_ns: int, previous_ns: int, gap_ratio: float) -> None:
        """Counts a decoded frame; a sample interval above `gap_ratio` × the running one is a gap (lost frame)."""
        self.frames += 1
        self.samples += sample_count
        if previous_ns <= 0 or frame_ns <= previous_ns:
            return
        interval = (frame_ns - previous_ns) / sample_count
        if self._interval_ns is not None and interval > gap_ratio * self._interval_ns:
            self.gaps += 1
            return
        if self._interval_ns is None:
            self._interval_ns = interval
        else:
            self._interval_ns += _INTERVAL_SMOOTHING * (interval - self._interval_ns)
        self.rate_hz = 1e9 / self._interval_ns


@dataclass
class DeviceHealth:
    """Counters of one Polar device across connections."""

    side: str
    available: bool = False
    reason: str = "not started"
    connect_attempts: int = 0
    sessions: int = 0  # connections that reached streaming
    reconnects: int = 0  # attempts after a lost or failed connection
    decode_errors: int = 0
    control_point_errors: int = 0
    device_stops: int = 0  # unsolicited stop indications
    heart_rate_measurements: int = 0
    clock_jumps: int = 0
    offset_ns: int | None = None
    streams: dict[str, StreamHealth] = field(default_factory=dict)

    def snapshot(self) -> DeviceHealth:
        """A copy that the device thread will not mutate."""
        return copy.deepcopy(self)
