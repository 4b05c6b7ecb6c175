"""The sensor-hub benchmark reports what `asa bench` needs (timings are reported, not asserted)."""

from __future__ import annotations

import pytest

from services.sensor_hub.bench import TARGETS, ppg_frames, run_benchmark
from services.sensor_hub.polar import pmd


def test_benchmark_frames_are_realistic_verity_ppg_frames() -> None:
    frames = ppg_frames(3)
    assert all(225 <= len(frame) <= 232 for frame in frames)
    decoded = pmd.decode_data_frame(frames[1], previous_timestamp_ns=pmd.parse_frame_header(frames[0]).timestamp_ns)
    assert decoded.samples.shape == (42, 4) and decoded.compressed


def test_benchmark_reports_rates_memory_and_targets() -> None:
    result = run_benchmark(seconds=0.05)
    for key in ("ppg_frames_per_s", "ppg_stream_frames_per_s", "radar_bytes_per_s", "peak_rss_bytes"):
        assert result[key] > 0
    assert result["targets"] == TARGETS
    assert isinstance(result["meets_targets"], bool)


@pytest.mark.bench
def test_full_benchmark() -> None:
    result = run_benchmark()
    print(result)
