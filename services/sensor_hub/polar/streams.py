"""Decoding a device's PMD notifications into host-timestamped sample batches (pure: time is an input)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.time import POLAR_EPOCH_OFFSET_NS, OffsetEstimator
from services.sensor_hub.polar.frames import decode_data_frame, parse_frame_header
from services.sensor_hub.polar.protocol import KIND_BY_MEASUREMENT, PmdDecodeError, StreamKind, measurement_name

# Device times past 2^62 ns (year 2146) are corrupt, and mapping them to host time would overflow int64.
_MAX_DEVICE_NS = 2**62


@dataclass(frozen=True, eq=False)
class SampleBatch:
    """One frame's samples with device time (ns since 2000-01-01) and host time (ns since the UTC epoch)."""

    kind: StreamKind
    device_timestamps_ns: np.ndarray
    host_timestamps_ns: np.ndarray
    samples: np.ndarray
    frame_ns: int
    previous_frame_ns: int  # 0 for the first frame after a start

    @property
    def unit(self) -> str:
        return self.kind.unit


@dataclass
class _Stream:
    factor: float
    sample_rate_hz: float


class PmdStreamDecoder:
    """Holds what decoding needs between frames: factor and rate per started measurement, the previous
    frame time per (measurement, frame type) as the SDK keys it, and the device → host clock offset."""

    def __init__(self, estimator: OffsetEstimator):
        self._estimator = estimator
        self._streams: dict[int, _Stream] = {}
        self._previous_ns: dict[tuple[int, int], int] = {}

    @property
    def offset_ns(self) -> int | None:
        return self._estimator.offset_ns

    @property
    def clock_jumps(self) -> int:
        return self._estimator.jumps

    def configure(self, kind: StreamKind, *, factor: float, sample_rate_hz: float) -> None:
        """Called when a measurement starts: timestamps restart from the rate (P = 0)."""
        measurement_type = kind.measurement_type
        self._streams[measurement_type] = _Stream(factor=factor, sample_rate_hz=sample_rate_hz)
        for key in [key for key in self._previous_ns if key[0] == measurement_type]:
            del self._previous_ns[key]

    def stop(self, kind: StreamKind) -> None:
        self._streams.pop(kind.measurement_type, None)

    def reset(self) -> None:
        """Forget every stream and the clock offset (a new connection; the device clock may have reset)."""
        self._streams.clear()
        self._previous_ns.clear()
        self._estimator.reset()

    def decode(self, data: bytes, host_ns: int) -> SampleBatch:
        """Decodes one data notification that arrived at host time `host_ns`."""
        header = parse_frame_header(data)
        if header.timestamp_ns >= _MAX_DEVICE_NS:
            raise PmdDecodeError(f"PMD frame time {header.timestamp_ns} ns is past year 2146: corrupt frame")
        stream = self._streams.get(header.measurement_type)
        kind = KIND_BY_MEASUREMENT.get(header.measurement_type)
        if stream is None or kind is None:
            raise PmdDecodeError(f"PMD frame for {measurement_name(header.measurement_type)}, which is not started")
        key = (header.measurement_type, header.frame_type)
        previous_ns = self._previous_ns.get(key, 0)
        # The SDK records the frame time before decoding, so one bad frame (or a clock step) costs one frame.
        self._previous_ns[key] = header.timestamp_ns
        frame = decode_data_frame(
            data, factor=stream.factor, previous_timestamp_ns=previous_ns, sample_rate_hz=stream.sample_rate_hz
        )
        # The frame time is the last sample's, so arrival − frame time bounds the offset from above.
        offset = self._estimator.update(header.timestamp_ns + POLAR_EPOCH_OFFSET_NS, host_ns)
        return SampleBatch(
            kind=kind,
            device_timestamps_ns=frame.timestamps_ns,
            host_timestamps_ns=frame.timestamps_ns + (POLAR_EPOCH_OFFSET_NS + offset),
            samples=frame.samples,
            frame_ns=header.timestamp_ns,
            previous_frame_ns=previous_ns,
        )
