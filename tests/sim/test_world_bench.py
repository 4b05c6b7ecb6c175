"""The simulation-core benchmark runs and reports every figure (no timing is asserted)."""

from sim.bench_world import run_benchmark


def test_benchmark_reports_render_step_and_memory_figures():
    figures = run_benchmark(seconds=0.3)
    assert figures["frames"] > 0
    for key in ("render_ms_p50", "render_ms_p99", "render_idle_ms_p50", "world_step_us", "sim_speed"):
        assert figures[key] > 0.0, key
    assert figures["render_ms_p99"] >= figures["render_ms_p50"]
    assert figures["peak_rss_bytes"] > 10_000_000
