"""The planning benchmark's report (its timing target is checked only under `-m bench`)."""

import pytest

from services.arm_controller.bench import PLAN_P99_TARGET_MS, run_planning_benchmark


def test_benchmark_reports_timings_outcomes_and_memory() -> None:
    report = run_planning_benchmark(n=10)
    assert sum(report["outcomes"].values()) == 10
    assert report["outcomes"].get("planned", 0) > 0
    assert 0.0 < report["ik_p50_ms"] <= report["ik_p99_ms"]
    assert 0.0 < report["plan_p50_ms"] <= report["plan_p99_ms"]
    assert report["peak_rss_bytes"] > 0
    assert report["target_plan_p99_ms"] == PLAN_P99_TARGET_MS


@pytest.mark.bench
def test_plan_p99_meets_the_target() -> None:
    report = run_planning_benchmark(n=500)
    assert report["meets_target"], report
