"""The coordinator benchmark's report (its latency and memory targets are checked only under `-m bench`)."""

import pytest

from services.coordinator.bench import TARGETS, run_benchmark


def test_benchmark_times_every_estimate_over_zenoh_and_in_process_and_measures_the_cpu_under_arm_streams():
    report = run_benchmark(n=20, cpu_s=1.0)
    assert report["samples"] == 20 and report["lost"] == 0
    assert 0.0 < report["latency_p50_ms"] <= report["latency_p99_ms"] <= report["latency_max_ms"]
    assert report["created_p99_ms"] > 0.0 and report["handler_p99_us"] > 0.0
    assert report["peak_rss_bytes"] > 10e6
    for figure in ("cpu_percent_idle", "cpu_percent_arms_affect", "cpu_percent_arms_geometry"):
        assert 0.0 <= report[figure] < 100.0, (figure, report)


@pytest.mark.bench
def test_latency_and_memory_meet_their_targets():
    report = run_benchmark()
    for figure, (op, bound) in TARGETS.items():
        assert (report[figure] <= bound) if op == "<=" else (report[figure] >= bound), (figure, report)
