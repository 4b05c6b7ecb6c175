"""Benchmark of the physiology and motion feature extractors on simulated live streams.

Each estimate is one 10 Hz tick: the samples of the last 100 ms are pushed (as they would arrive), then the
features are computed; only the `features()` call is timed for the p50/p99 figures. Run as
`python -m services.estimator.features_bench [seconds]` to print the result as JSON.
"""

from __future__ import annotations

import json
import resource
import sys
import time

import numpy as np

from services.estimator.motion import MotionExtractor
from services.estimator.physio import PhysioExtractor
from sim.signals.imu import ImuSynth, still
from sim.signals.ppg import PpgSynth
from sim.signals.radar import RadarSynth

NS_PER_S = 1_000_000_000
TICK_NS = 100_000_000
# The physiology window must be full before timings mean anything.
WARMUP_TICKS = 110
PPG_RATE_HZ = 135.0


def _percentiles_ms(samples_s: list[float]) -> tuple[float, float]:
    p50, p99 = np.percentile(np.asarray(samples_s) * 1e3, (50, 99))
    return float(p50), float(p99)


def _time_physio(budget_s: float) -> tuple[list[float], list[float]]:
    rng = np.random.default_rng(0)
    ppg, radar = PpgSynth(PPG_RATE_HZ, rng), RadarSynth(rng)
    ex = PhysioExtractor(PPG_RATE_HZ)
    push_s: list[float] = []
    feat_s: list[float] = []
    deadline = time.perf_counter() + budget_s
    k = 0
    while k < WARMUP_TICKS + 20 or time.perf_counter() < deadline:
        k += 1
        t_ns = k * TICK_NS
        t, x = ppg.step(t_ns, 72.0, 1.0, 0.1)
        breaths = [r for r in radar.step(t_ns, 15.0, 72.0) if r.kind == "breath"]
        t0 = time.perf_counter()
        ex.push_ppg(t, x)
        for r in breaths:
            ex.push_resp(r.t_ns, r.value)
        t1 = time.perf_counter()
        ex.features(t_ns)
        t2 = time.perf_counter()
        if k > WARMUP_TICKS:
            push_s.append(t1 - t0)
            feat_s.append(t2 - t1)
    return push_s, feat_s


def _time_motion(budget_s: float) -> tuple[list[float], list[float]]:
    imu = ImuSynth(np.random.default_rng(1))
    ex = MotionExtractor()
    pose = still()
    push_s: list[float] = []
    feat_s: list[float] = []
    deadline = time.perf_counter() + budget_s
    k = 0
    while k < 40 or time.perf_counter() < deadline:
        k += 1
        t_ns = k * TICK_NS
        chunk = imu.step(t_ns, pose, 1.0)
        t0 = time.perf_counter()
        for kind, (t, v) in chunk.items():
            ex.push(kind, t, v)
        t1 = time.perf_counter()
        ex.features(t_ns)
        t2 = time.perf_counter()
        if k > 20:
            push_s.append(t1 - t0)
            feat_s.append(t2 - t1)
    return push_s, feat_s


def _ppg_synth_realtime_factor(budget_s: float) -> float:
    """Simulated seconds of 135 Hz, 4-channel PPG produced per wall-clock second (100 ms steps, with motion)."""
    synth = PpgSynth(PPG_RATE_HZ, np.random.default_rng(2))
    k = 0
    start = time.perf_counter()
    while k < 100 or time.perf_counter() - start < budget_s:
        k += 1
        synth.step(k * TICK_NS, 72.0, 1.0, 0.3)
        synth.pop_beats()
    return k * TICK_NS / NS_PER_S / (time.perf_counter() - start)


def run_benchmark(seconds: float = 3.0) -> dict[str, float]:
    """Spend about `seconds` of wall-clock time (a third per part) and report per-estimate latencies (ms), the
    PPG simulator's real-time factor, and the process's peak resident memory."""
    physio_push, physio_feat = _time_physio(seconds / 3)
    motion_push, motion_feat = _time_motion(seconds / 3)
    rtf = _ppg_synth_realtime_factor(seconds / 3)
    physio_p50, physio_p99 = _percentiles_ms(physio_feat)
    motion_p50, motion_p99 = _percentiles_ms(motion_feat)
    return {
        "physio_features_p50_ms": physio_p50,
        "physio_features_p99_ms": physio_p99,
        "physio_push_p99_ms": _percentiles_ms(physio_push)[1],
        "motion_features_p50_ms": motion_p50,
        "motion_features_p99_ms": motion_p99,
        "motion_push_p99_ms": _percentiles_ms(motion_push)[1],
        "estimates": float(len(physio_feat) + len(motion_feat)),
        "ppg_synth_realtime_factor": rtf,
        # ru_maxrss is in KiB on Linux.
        "peak_rss_bytes": float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024),
    }


if __name__ == "__main__":
    print(json.dumps(run_benchmark(float(sys.argv[1]) if len(sys.argv) > 1 else 3.0), indent=2))
