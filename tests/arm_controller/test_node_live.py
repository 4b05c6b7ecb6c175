"""The arm controller live over Zenoh: `python -m services.arm_controller` with the deploy config, a router, and
simulated arms in this process (the live benchmark's set-up, run briefly; figures are the benchmark's job)."""

from services.arm_controller.bench_live import run_benchmark


def test_the_live_controller_relays_both_pairs_and_runs_assists_over_zenoh():
    result = run_benchmark(episodes=2, relay_s=0.5)
    assert result["assist_episodes"] == 2  # each got its first trajectory command and completed
    assert set(result["relay_hz"]) == {"left", "right"} and result["relay_hz_min"] > 0
    assert result["peak_rss_bytes"] > 0 and result["cycle_p99_ms"] is not None
