"""The recorder benchmark's report (its CPU and memory targets are checked only under `-m bench`)."""

import pytest

from services.recorder.bench import TARGETS, run_benchmark


def test_benchmark_records_every_published_message_and_reports_cpu_against_the_bare_subscriber():
    report = run_benchmark(seconds=2.0)
    assert report["published"] > 1000 and report["recorded"] == report["published"]
    assert report["cpu_percent"] > 0.0 and report["baseline_cpu_percent"] > 0.0
    assert report["ratio"] == pytest.approx(report["cpu_percent"] / report["baseline_cpu_percent"], rel=0.01)
    assert 10e6 < report["peak_rss_bytes"] < 250e6 and report["bytes_per_s"] > 0


@pytest.mark.bench
def test_cpu_and_memory_meet_their_targets():
    report = run_benchmark()
    for figure, (op, bound) in TARGETS.items():
        assert (report[figure] <= bound) if op == "<=" else (report[figure] >= bound), (figure, report)
