"""The fusion benchmark reports its numbers (run with `pytest -m bench`)."""

import pytest

from services.estimator.fusion.bench import run_benchmark


@pytest.mark.bench
def test_fusion_benchmark_reports_latency_rss_and_training_time_from_a_torch_free_runtime() -> None:
    result = run_benchmark(n=1000)
    print(result)
    assert result["runtime_imports_torch"] is False
    assert result["calls"] == 1000
    for key in ("fusion_p50_ms", "fusion_p99_ms", "session_p99_ms", "peak_rss_bytes", "train_s"):
        assert result[key] > 0
    assert result["fusion_p50_ms"] <= result["fusion_p99_ms"]
    assert result["parity_max_abs"] <= 1e-5
