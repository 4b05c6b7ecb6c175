"""Host timestamps, per-stream frame-time memory and health counting of the PMD stream decoder."""

from __future__ import annotations

import numpy as np
import pytest

from common.time import NS_PER_S, POLAR_EPOCH_OFFSET_NS, OffsetEstimator
from services.sensor_hub.polar import pmd
from services.sensor_hub.polar.encode import encode_delta_frame
from services.sensor_hub.polar.health import StreamHealth
from services.sensor_hub.polar.streams import PmdStreamDecoder

T0 = 800 * 10**15  # device time, ns since 2000
HOST_AHEAD = 123 * NS_PER_S  # host clock − device clock (in the Unix epoch)


def ppg_frame(t_ns: int, n: int = 10, value: int = 1000) -> bytes:
    samples = np.full((n, 4), value, dtype=np.int64) + np.arange(n)[:, None]
    return encode_delta_frame(1, t_ns, samples, frame_type=0, reference_bits=24)


def decoder() -> PmdStreamDecoder:
    d = PmdStreamDecoder(OffsetEstimator(window=8, jump_threshold_ns=NS_PER_S // 2))
    d.configure(pmd.StreamKind.PPG, factor=1.0, sample_rate_hz=55)
    return d


def host_arrival(t_device: int, latency_ns: int) -> int:
    return t_device + POLAR_EPOCH_OFFSET_NS + HOST_AHEAD + latency_ns


def test_host_time_is_device_time_plus_smallest_observed_offset() -> None:
    d = decoder()
    first = d.decode(ppg_frame(T0), host_arrival(T0, 30_000_000))
    assert first.host_timestamps_ns[-1] == host_arrival(T0, 30_000_000)
    t1 = T0 + 10 * NS_PER_S // 55
    second = d.decode(ppg_frame(t1), host_arrival(t1, 8_000_000))
    np.testing.assert_array_equal(
        second.host_timestamps_ns, second.device_timestamps_ns + POLAR_EPOCH_OFFSET_NS + HOST_AHEAD + 8_000_000
    )
    assert d.offset_ns == HOST_AHEAD + 8_000_000


def test_first_frame_uses_rate_later_frames_use_previous_time() -> None:
    d = decoder()
    first = d.decode(ppg_frame(T0), host_arrival(T0, 0))
    assert first.previous_frame_ns == 0
    # The SDK computes in doubles: at ~8e17 ns one ulp is 128 ns, so sample spacing is 1e9/55 ± 128 ns.
    assert np.all(np.abs(np.diff(first.device_timestamps_ns) - 1e9 / 55) <= 128)
    t1 = T0 + 250_000_000  # firmware may stream slower than it reports: timestamps win
    second = d.decode(ppg_frame(t1), host_arrival(t1, 0))
    assert second.previous_frame_ns == T0
    assert np.all(np.abs(np.diff(second.device_timestamps_ns) - 25_000_000) <= 128)


def test_frame_time_is_remembered_even_when_the_frame_is_refused() -> None:
    d = decoder()
    d.decode(ppg_frame(T0), host_arrival(T0, 0))
    earlier = T0 - NS_PER_S  # a device clock step backwards
    with pytest.raises(pmd.PmdDecodeError, match="not after the previous"):
        d.decode(ppg_frame(earlier), host_arrival(T0, 0))
    later = earlier + 10 * NS_PER_S // 55
    assert d.decode(ppg_frame(later), host_arrival(T0, 0)).previous_frame_ns == earlier


def test_restart_forgets_previous_frame_time() -> None:
    d = decoder()
    d.decode(ppg_frame(T0), host_arrival(T0, 0))
    d.configure(pmd.StreamKind.PPG, factor=1.0, sample_rate_hz=55)
    assert d.decode(ppg_frame(T0 + NS_PER_S), host_arrival(T0, 0)).previous_frame_ns == 0


def test_frame_of_a_measurement_not_started_is_refused() -> None:
    d = decoder()
    acc = encode_delta_frame(2, T0, np.zeros((3, 3), dtype=np.int64), frame_type=1, reference_bits=16)
    with pytest.raises(pmd.PmdDecodeError, match="ACC, which is not started"):
        d.decode(acc, host_arrival(T0, 0))


def test_clock_jump_is_followed_after_confirmation() -> None:
    d = decoder()
    t = T0
    for _ in range(3):
        d.decode(ppg_frame(t), host_arrival(t, 0))
        t += 10 * NS_PER_S // 55
    reset_clock = 10 * NS_PER_S  # the device clock restarted near its fixed default date
    for i in range(3):
        arrival = host_arrival(t, 0) + i * 10 * NS_PER_S // 55
        d.configure(pmd.StreamKind.PPG, factor=1.0, sample_rate_hz=55)
        batch = d.decode(ppg_frame(reset_clock + i * NS_PER_S), arrival)
    assert d.clock_jumps == 1
    assert abs(batch.host_timestamps_ns[-1] - arrival) < NS_PER_S


def test_stream_health_counts_rate_and_gaps_from_device_time() -> None:
    health = StreamHealth()
    t = 0
    health.observe(10, 1_000, 0, 1.5)
    for _ in range(5):
        health.observe(10, t + 200_000_000, t, 1.5)  # 10 samples in 200 ms: 50 Hz
        t += 200_000_000
    health.observe(10, t + 400_000_000, t, 1.5)  # one lost frame
    assert (health.frames, health.samples, health.gaps) == (7, 70, 1)
    assert health.rate_hz == pytest.approx(50.0)
