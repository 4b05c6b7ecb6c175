"""The feature benchmark runs and reports every figure (no timing is asserted)."""

from __future__ import annotations

import math

from services.estimator.features_bench import run_benchmark


def test_benchmark_reports_latencies_realtime_factor_and_peak_rss():
    result = run_benchmark(seconds=0.3)
    for key in ("physio_features_p99_ms", "motion_features_p99_ms", "ppg_synth_realtime_factor", "peak_rss_bytes"):
        assert math.isfinite(result[key]) and result[key] > 0, key
    assert result["physio_features_p50_ms"] <= result["physio_features_p99_ms"]
    assert result["estimates"] >= 40
