"""The dashboard live over real Zenoh, in this process: its own peer session listening on a free loopback port,
the service loop on a thread (as `run_live` runs it, without signal handling), and a second peer for the test."""

from __future__ import annotations

import json
import threading
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import msgspec

from common import keys
from common.bus import Bus, open_zenoh
from common.config import BusConfig, load_config
from common.runtime import LiveContext
from common.runtime.health import HealthReporter, LoopLag
from services.dashboard.config import DashboardConfig
from services.dashboard.node import Dashboard
from tests.integration.harness import free_port, wait_until

SITE = "dashtest"


@dataclass
class LiveDashboard:
    service: Dashboard
    bus: Bus  # the test's own peer session

    @property
    def url(self) -> str:
        assert self.service.server is not None
        return self.service.server.url


def _sees(service: Dashboard, name: str) -> bool:
    assert service.server is not None
    with urllib.request.urlopen(service.server.url + "api/view", timeout=2) as r:
        rows = json.loads(r.read())["view"]["services"]
    return any(row["name"] == name and row["alive"] for row in rows)


@contextmanager
def live_dashboard(overrides: list[str] | None = None) -> Iterator[LiveDashboard]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg = load_config(None, DashboardConfig, ["http.port=0", "runtime.health_period_s=0.2", *(overrides or [])])
    cfg = msgspec.structs.replace(cfg, bus=BusConfig(site=SITE, connect=[], listen=[endpoint], lease_ms=1000))
    dash_bus = open_zenoh(cfg.bus)
    ctx = LiveContext(dash_bus, "dashboard", LoopLag())
    service = Dashboard(cfg)
    service.start(ctx)
    HealthReporter(ctx, service, ctx.lag, cfg.runtime.health_period_s)
    dash_bus.liveliness_token(keys.liveliness(SITE, "dashboard"))
    loop = threading.Thread(target=ctx.run, name="dashboard-loop", daemon=True)
    loop.start()
    test_bus = open_zenoh(BusConfig(site=SITE, connect=[endpoint], listen=["tcp/127.0.0.1:0"], lease_ms=1000))
    try:
        # both directions routed: the test sees the dashboard's token, the dashboard sees the test's token
        wait_until(lambda: test_bus.alive(keys.liveliness(SITE, "dashboard"), 0.2), 10, "the dashboard's liveliness")
        test_bus.liveliness_token(keys.liveliness(SITE, "browser-test"))
        wait_until(lambda: _sees(service, "browser-test"), 10, "the dashboard to see the test's session")
        yield LiveDashboard(service, test_bus)
    finally:
        test_bus.close()
        ctx.stop()
        loop.join(5)
        service.stop()
        dash_bus.close()
