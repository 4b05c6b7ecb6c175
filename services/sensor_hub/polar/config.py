"""Typed settings of one Polar Verity Sense: which device, which forearm, which streams at which rates."""

from __future__ import annotations

from typing import Literal

import msgspec

from services.sensor_hub.backoff import BackoffPolicy
from services.sensor_hub.polar.protocol import MIN_PPG_MTU, StreamKind

Side = Literal["left", "right"]


class StreamConfig(msgspec.Struct, frozen=True, kw_only=True):
    """One PMD stream. `range` is ±g for ACC and deg/s for GYRO; None takes the largest the device offers."""

    sample_rate_hz: int
    enabled: bool = True
    range: int | None = None

    def __post_init__(self) -> None:
        if self.sample_rate_hz <= 0:
            raise ValueError(f"stream sample_rate_hz must be > 0, got {self.sample_rate_hz}")
        if self.range is not None and self.range <= 0:
            raise ValueError(f"stream range must be > 0, got {self.range}")


def _stream(rate: int, range_: int | None = None) -> StreamConfig:
    return msgspec.field(default_factory=lambda: StreamConfig(sample_rate_hz=rate, range=range_))


class PolarDeviceConfig(msgspec.Struct, frozen=True, kw_only=True):
    """A Verity Sense on one forearm, found by BLE address or advertised name (e.g. 'Polar Sense B5F4A624').

    Defaults are the Verity's non-SDK-mode rates (REFERENCE.md §Polar); other rates need `sdk_mode`.
    """

    side: Side
    address: str | None = None
    name: str | None = None
    ppg: StreamConfig = _stream(55)
    acc: StreamConfig = _stream(52, 8)
    gyro: StreamConfig = _stream(52, 2000)
    mag: StreamConfig = _stream(50)
    heart_rate: bool = True
    sdk_mode: bool = False
    min_mtu: int = MIN_PPG_MTU
    scan_timeout_s: float = 10.0
    control_timeout_s: float = 5.0
    reconnect: BackoffPolicy = msgspec.field(default_factory=BackoffPolicy)
    offset_window: int = 256
    clock_jump_ms: float = 500.0
    gap_ratio: float = 1.5  # a frame whose sample interval exceeds this × the running interval is a gap

    def __post_init__(self) -> None:
        if not (self.address or self.name):
            raise ValueError(f"Polar device on the {self.side} side needs an address or a name")
        if self.min_mtu < 23:
            raise ValueError(f"min_mtu must be >= 23 (the ATT minimum), got {self.min_mtu}")
        for field, value in (("scan_timeout_s", self.scan_timeout_s), ("control_timeout_s", self.control_timeout_s)):
            if not value > 0:
                raise ValueError(f"Polar {field} must be > 0 s, got {value}")
        if self.offset_window < 1 or not self.clock_jump_ms > 0:
            raise ValueError("Polar offset_window must be >= 1 and clock_jump_ms > 0")
        if not self.gap_ratio > 1:
            raise ValueError(f"Polar gap_ratio must be > 1, got {self.gap_ratio}")

    @property
    def label(self) -> str:
        """'left Polar (Polar Sense B5F4A624)' for log lines."""
        return f"{self.side} Polar ({self.address or self.name})"

    def stream(self, kind: StreamKind) -> StreamConfig:
        return getattr(self, kind.value)

    @property
    def enabled_streams(self) -> tuple[StreamKind, ...]:
        return tuple(kind for kind in StreamKind if self.stream(kind).enabled)
