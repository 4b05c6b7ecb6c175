"""Per-sample timestamps for a PMD frame, computed exactly as the Polar SDK does (PmdTimeStampUtils)."""

from __future__ import annotations

import numpy as np

from services.sensor_hub.polar.protocol import PmdDecodeError

_INT64_LIMIT = float(2**63)


def sample_timestamps(frame_ns: int, count: int, previous_ns: int, sample_rate_hz: float | None) -> np.ndarray:
    """Timestamps (int64 ns, device epoch) of `count` samples whose last one was taken at `frame_ns`.

    P = `previous_ns` is the previous frame's time for the same (measurement, frame type), 0 after a start.
    P = 0: Δ = 10⁹/rate, first = T − Δ(n−1); else Δ = (T − P)/n, first = P + Δ. Sample i < n−1 gets
    round-half-even(first + Δi) in double precision, the last exactly T (REFERENCE.md §Polar). Doubles keep
    bit-for-bit parity with the SDK; at real device times (~8e17 ns) that quantizes inner samples to 128 ns.
    """
    if count <= 0:
        raise PmdDecodeError(f"PMD frame holds {count} samples; a frame needs at least one")
    if previous_ns < 0:
        raise PmdDecodeError(f"previous PMD frame timestamp must be >= 0 ns, got {previous_ns}")
    delta = _sample_interval(frame_ns, count, previous_ns, sample_rate_hz)
    if previous_ns == 0:
        first = float(frame_ns) - delta * (count - 1)
        if first <= 0:
            raise PmdDecodeError(f"PMD first sample time {first:.0f} ns is not positive (frame {frame_ns} ns)")
    else:
        first = float(previous_ns) + delta
    stamps = first + delta * np.arange(count - 1, dtype=np.float64)
    if count > 1 and np.rint(stamps[-1]) >= _INT64_LIMIT:
        raise PmdDecodeError(f"PMD sample timestamps overflow int64 near frame time {frame_ns} ns")
    out = np.empty(count, dtype=np.int64)
    out[:-1] = np.rint(stamps)
    out[-1] = frame_ns
    return out


def _sample_interval(frame_ns: int, count: int, previous_ns: int, sample_rate_hz: float | None) -> float:
    if previous_ns == 0:
        if sample_rate_hz is None or not sample_rate_hz > 0:
            raise PmdDecodeError(
                "PMD sample timestamps need the stream's sample rate for the first frame after a start "
                f"(no previous frame time); got sample_rate_hz={sample_rate_hz}"
            )
        # The SDK's own order of operations, (1/rate)·1000·1000·1000, so rounding matches it bit for bit.
        return (1.0 / float(sample_rate_hz)) * 1000 * 1000 * 1000
    if frame_ns <= previous_ns:
        raise PmdDecodeError(f"PMD frame time {frame_ns} ns is not after the previous frame's {previous_ns} ns")
    return float(frame_ns - previous_ns) / count
