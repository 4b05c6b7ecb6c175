"""`asa up`'s end-of-run summary gives each service's CPU as the mean over its settled health reports (the
figure DESIGN §7 budgets), its busiest report, and its peak RSS, not whatever the last report said."""

from common import keys
from common.bus import InProcNetwork
from common.messages import Health
from services.launcher.monitor import SETTLE_S, StackMonitor, format_summary


def _health(t_ns: int, uptime_s: float, cpu: float, rss_mb: float) -> Health:
    return Health(
        t_ns=t_ns, service="recorder", host="h", pid=1, uptime_s=uptime_s, rss_bytes=int(rss_mb * 1e6),
        cpu_percent=cpu, loop_lag_p99_ms=0.5, loop_lag_max_ms=1.0,
    )  # fmt: skip


def test_summary_cpu_is_the_mean_of_settled_reports_with_their_max_and_the_peak_rss():
    net = InProcNetwork("t")
    monitor = StackMonitor(net.session(), "t")
    pub = net.session().publisher(keys.health("t", "recorder"), Health)
    # start-up (model loads) is busy and not the service's usage; then 10, 20, 30 %: the mean is not the last report
    reports = [(1.0, 95.0, 40.0), (SETTLE_S - 0.5, 60.0, 52.0), (SETTLE_S, 10.0, 55.0), (SETTLE_S + 1, 20.0, 61.0),
               (SETTLE_S + 2, 30.0, 58.0)]  # fmt: skip
    for k, (uptime, cpu, rss) in enumerate(reports):
        pub.put(_health(k * 1_000_000_000, uptime, cpu, rss))
        net.run_for(1.0)
    usage = monitor.summary(10.0)["services"]["recorder"]
    assert usage["cpu_percent"] == 20.0  # (10 + 20 + 30) / 3
    assert usage["cpu_percent_max"] == 30.0
    assert usage["rss_mb"] == 58.0 and usage["rss_mb_peak"] == 61.0
    assert "recorder: 58.0 MB (peak 61.0), 20.0% CPU mean (max 30.0% in a report)" in format_summary(
        monitor.summary(10.0)
    )


def test_a_service_that_has_not_settled_reports_its_last_figure():
    net = InProcNetwork("t")
    monitor = StackMonitor(net.session(), "t")
    net.session().publisher(keys.health("t", "recorder"), Health).put(_health(0, 1.0, 80.0, 40.0))
    net.run_for(1.0)
    usage = monitor.summary(2.0)["services"]["recorder"]
    assert usage["cpu_percent"] == 80.0 and usage["cpu_percent_max"] == 80.0
