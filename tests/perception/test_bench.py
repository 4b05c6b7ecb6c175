import pytest

from services.perception.bench import run_benchmark, run_trigger_benchmark


def test_benchmark_pipeline_localizes_every_synthetic_object():
    result = run_benchmark(seconds=0.0)
    assert result["frames"] == 1
    assert result["objects_per_frame"] == result["localized_per_frame"] == 8
    assert set(result) >= {"fps", "detect_ms", "depth_ms", "deproject_ms", "peak_rss_bytes"}


@pytest.mark.bench
def test_perception_benchmark_reports_throughput():
    result = run_benchmark(seconds=3.0)
    print(result)
    assert result["fps"] > 0 and result["peak_rss_bytes"] > 0


@pytest.mark.bench
def test_trigger_benchmark_reports_update_time():
    result = run_trigger_benchmark()
    print(result)
    assert result["update_us"] > 0
