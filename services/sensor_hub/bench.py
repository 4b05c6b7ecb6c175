"""Sensor-hub protocol benchmark: PMD frame decoding and LD6002 parsing throughput, single thread."""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Callable

import numpy as np

from common.runtime.health import peak_rss_bytes
from common.time import NS_PER_S, POLAR_EPOCH_OFFSET_NS, OffsetEstimator
from services.sensor_hub.polar.encode import encode_delta_frame
from services.sensor_hub.polar.frames import decode_data_frame
from services.sensor_hub.polar.protocol import MeasurementType, StreamKind
from services.sensor_hub.polar.streams import PmdStreamDecoder
from services.sensor_hub.radar.ld6002 import TYPE_PHASES, Ld6002Parser, RadarReading, encode_frame, encode_reading

PPG_RATE_HZ = 55
PPG_SAMPLES_PER_FRAME = 42  # a Verity PPG delta frame: reference + one block of 41 × 4 × 10-bit deltas
T0_NS = 790 * 10**15
TARGETS = {
    "ppg_frames_per_s": 20_000.0,
    "radar_bytes_per_s": 138_240.0,  # the LD6002 line rate: 1 382 400 baud, 10 bits per byte
    "peak_rss_bytes": 150e6,  # the sensor_hub process budget (DESIGN.md §7)
}


def ppg_frames(count: int) -> list[bytes]:
    """Consecutive realistic PPG delta frames (~229 bytes): 3 green channels and ambient, 24-bit counts."""
    rng = np.random.default_rng(7)
    frames = []
    period_ns = NS_PER_S // PPG_RATE_HZ
    for i in range(count):
        k = np.arange(i * PPG_SAMPLES_PER_FRAME, (i + 1) * PPG_SAMPLES_PER_FRAME)
        pulse = 2500 * np.sin(2 * np.pi * 1.2 * k / PPG_RATE_HZ)[:, None]
        green = 200_000 + pulse * np.array([1.0, 0.9, 0.8]) + rng.normal(0, 15, (len(k), 3))
        ambient = -30_000 + rng.normal(0, 15, (len(k), 1))
        samples = np.hstack([green, ambient]).astype(np.int64)
        t_ns = T0_NS + (i + 1) * PPG_SAMPLES_PER_FRAME * period_ns
        frames.append(encode_delta_frame(MeasurementType.PPG, t_ns, samples, frame_type=0, reference_bits=24))
    return frames


def radar_stream(size: int) -> bytes:
    """LD6002 output as it comes off the UART: phases, rates and distance frames back to back."""
    cycle = b"".join(
        [
            encode_frame(TYPE_PHASES, struct.pack("<3f", 0.1, 0.2, 0.3)),
            encode_reading(RadarReading("breath_rate", 15.5)),
            encode_reading(RadarReading("heart_rate", 71.0)),
            encode_reading(RadarReading("distance", 92.0)),
        ]
    )
    return cycle * (size // len(cycle) + 1)


def _rate(seconds: float, step: Callable[[], int]) -> float:
    """Units per second of `step()` (which returns how many units it processed) over about `seconds`."""
    done, start = 0, time.perf_counter()
    deadline = start + seconds
    while True:
        done += step()
        now = time.perf_counter()
        if now >= deadline:
            return done / (now - start)


def bench_ppg_decode(seconds: float) -> float:
    frames = ppg_frames(64)
    previous = [T0_NS] + [int.from_bytes(f[1:9], "little") for f in frames[:-1]]

    def step() -> int:
        for frame, prev in zip(frames, previous, strict=True):
            decode_data_frame(frame, previous_timestamp_ns=prev, sample_rate_hz=PPG_RATE_HZ)
        return len(frames)

    return _rate(seconds, step)


def bench_ppg_stream(seconds: float) -> float:
    """The client's per-notification path: header, frame-time memory, decode, host-time mapping."""
    frames = ppg_frames(64)
    decoder = PmdStreamDecoder(OffsetEstimator())
    host_ns = [int.from_bytes(f[1:9], "little") + POLAR_EPOCH_OFFSET_NS + 20_000_000 for f in frames]

    def step() -> int:
        decoder.configure(StreamKind.PPG, factor=1.0, sample_rate_hz=PPG_RATE_HZ)  # restarts the frame chain
        for frame, arrival in zip(frames, host_ns, strict=True):
            decoder.decode(frame, arrival)
        return len(frames)

    return _rate(seconds, step)


def bench_radar(seconds: float, chunk: int = 64) -> float:
    stream = radar_stream(64 * 1024)
    chunks = [stream[i : i + chunk] for i in range(0, len(stream), chunk)]

    def step() -> int:
        parser = Ld6002Parser()
        for piece in chunks:
            parser.feed(piece)
        return len(stream)

    return _rate(seconds, step)


def run_benchmark(seconds: float = 2.0) -> dict:
    """Measures throughput for about `seconds` in total and reports it with the targets and peak RSS."""
    ppg_frame_bytes = len(ppg_frames(1)[0])
    result = {
        "ppg_frames_per_s": bench_ppg_decode(seconds * 0.5),
        "ppg_stream_frames_per_s": bench_ppg_stream(seconds * 0.25),
        "radar_bytes_per_s": bench_radar(seconds * 0.25),
        "ppg_frame_bytes": ppg_frame_bytes,
        "peak_rss_bytes": peak_rss_bytes(),
        "targets": dict(TARGETS),
    }
    result["meets_targets"] = (
        result["ppg_frames_per_s"] >= TARGETS["ppg_frames_per_s"]
        and result["radar_bytes_per_s"] >= TARGETS["radar_bytes_per_s"]
        and result["peak_rss_bytes"] <= TARGETS["peak_rss_bytes"]
    )
    return result


if __name__ == "__main__":
    print(json.dumps(run_benchmark(), indent=2))
