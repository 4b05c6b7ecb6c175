"""The dashboard service on the in-process bus: bus binding, HTTP routes, immediate banner push, stop button."""

from __future__ import annotations

import http.client
import json
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass

import msgspec
import pytest

from common import keys
from common.bus import InProcBus, InProcNetwork, Mode
from common.config import load_config
from common.images import decode_jpeg
from common.messages import Health, OperatorStop
from common.runtime import BatchService, start_batch
from services.dashboard.config import DashboardConfig
from services.dashboard.node import Dashboard
from tests.dashboard.samples import T0, S, camera_frame, display, episode, estimate

SITE = "sim"


@dataclass
class Rig:
    net: InProcNetwork
    probe: InProcBus
    svc: BatchService
    stops: list[OperatorStop]

    @property
    def dashboard(self) -> Dashboard:
        return self.svc.service  # type: ignore[return-value]

    @property
    def base(self) -> str:
        assert self.dashboard.server is not None
        return f"http://127.0.0.1:{self.dashboard.server.port}"

    def get(self, path: str) -> tuple[int, bytes, str]:
        try:
            with urllib.request.urlopen(self.base + path, timeout=5) as r:
                return r.status, r.read(), r.headers.get("Content-Type", "")
        except urllib.error.HTTPError as exc:
            return exc.code, exc.read(), exc.headers.get("Content-Type", "")

    def view(self) -> dict:
        return json.loads(self.get("/api/view")[1])

    def post_stop(self, body: bytes, headers: dict[str, str]) -> int:
        req = urllib.request.Request(self.base + "/api/stop", data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=5) as r:
                return r.status
        except urllib.error.HTTPError as exc:
            return exc.code


@pytest.fixture
def rig() -> Iterator[Rig]:
    net = InProcNetwork(SITE)
    net.clock.advance_to(T0)  # the session's event time, like a live bus
    probe = net.session()
    stops: list[OperatorStop] = []
    probe.subscribe(keys.operator_stop(SITE), OperatorStop, lambda k, m: stops.append(m), mode=Mode.FIFO)
    cfg = load_config(None, DashboardConfig, ["http.port=0", "camera.fps=10.0"])
    svc = start_batch(Dashboard, cfg, net)
    yield Rig(net, probe, svc, stops)
    svc.close()


def test_view_reflects_the_bus_and_banners_are_pushed_before_the_periodic_update(rig):
    for i in range(10):
        rig.probe.publish(keys.affect(SITE, "P01"), estimate(T0 + i * S // 10, 0.6))
    rig.net.run_for(0.5)
    version = rig.dashboard.hub._version
    rig.probe.publish(keys.assist_episode(SITE, "left"), episode(T0 + S // 2, "e1", "triggered", "adverse held 1 s"))
    rig.net.run_for(0.001)  # far less than the 100 ms push period
    assert rig.dashboard.hub._version == version + 1
    view = rig.view()
    assert view["view"]["banners"][0]["phase"] == "starting"
    assert view["view"]["banners"][0]["why"] == "adverse held 1 s"
    assert len(view["timeline"]["points"]) == 10 and view["timeline"]["full"]
    assert view["view"]["theta"] == 0.5 and view["view"]["theta_source"].endswith("coordinator.toml")


def test_updates_are_pushed_at_the_configured_rate_while_data_flows(rig):
    rig.net.run_for(0.05)
    v0 = rig.dashboard.hub._version
    for _ in range(40):  # 20 Hz estimates for 2 s
        rig.probe.publish(keys.affect(SITE, "P01"), estimate(rig.net.clock.now_ns(), 0.2))
        rig.net.run_for(0.05)
    assert 19 <= rig.dashboard.hub._version - v0 <= 21  # 10 Hz, not one push per estimate


def test_stop_and_release_buttons_publish_operator_stops_from_the_dashboard(rig):
    json_headers = {"Content-Type": "application/json"}
    assert rig.post_stop(b'{"active": true}', json_headers) == 202
    assert rig.post_stop(b'{"active": false, "reason": "ready again"}', json_headers) == 202
    rig.net.run_for(0.01)
    assert [(s.source, s.active) for s in rig.stops] == [("dashboard", True), ("dashboard", False)]
    assert rig.stops[1].reason == "ready again" and rig.stops[0].reason


def test_stop_requests_from_elsewhere_are_refused(rig):
    assert rig.post_stop(b'{"active": false}', {"Content-Type": "text/plain"}) == 400
    foreign = {"Content-Type": "application/json", "Origin": "http://evil.example"}
    assert rig.post_stop(b'{"active": false}', foreign) == 403
    assert rig.post_stop(b'{"active": "no"}', {"Content-Type": "application/json"}) == 400
    rig.net.run_for(0.01)
    assert rig.stops == []


def test_camera_frames_are_served_as_jpeg_and_bad_ones_counted(rig):
    assert rig.get("/camera.jpg")[0] == 204
    rig.probe.publish(keys.sim_rgbd_camera(SITE, "overhead"), camera_frame(T0, 1))
    rig.net.run_for(0.2)
    status, body, ctype = rig.get("/camera.jpg")
    assert (status, ctype) == (200, "image/jpeg") and decode_jpeg(body).shape == (240, 320, 3)
    bad = msgspec.structs.replace(camera_frame(T0, 2), color=b"garbage")
    rig.probe.publish(keys.rgbd(SITE, "overhead"), bad)
    rig.net.run_for(0.2)
    cam = rig.view()["view"]["camera"]
    assert cam["seq"] == 1 and cam["decode_errors"] == 1 and "frame 2" in cam["last_error"]


def test_pages_and_assets_are_served_locally_and_nothing_else(rig):
    for path, ctype in [("/", "text/html"), ("/experimenter", "text/html"), ("/static/live.js", "text/javascript"),
                        ("/static/dashboard.css", "text/css")]:  # fmt: skip
        status, body, got = rig.get(path)
        assert status == 200 and got.startswith(ctype), path
        assert b"http://" not in body and b"https://" not in body, f"{path} must not load remote assets"
    for path in ("/static/../node.py", "/static/node.py", "/nope"):
        assert rig.get(path)[0] == 404


def test_events_stream_starts_with_the_current_frame(rig):
    rig.probe.publish(keys.operator_display(SITE), display(T0, "", "info", "trial starts"))
    rig.net.run_for(0.2)
    conn = http.client.HTTPConnection("127.0.0.1", rig.dashboard.server.port, timeout=5)
    conn.request("GET", "/events")
    resp = conn.getresponse()
    assert resp.status == 200 and resp.getheader("Content-Type") == "text/event-stream"
    lines = [resp.fp.readline() for _ in range(2)]
    conn.close()
    assert lines[0] == b"retry: 1000\n" and lines[1].startswith(b"data: ")
    frame = json.loads(lines[1][len(b"data: ") :])
    assert frame["view"]["notices"][0]["text"] == "trial starts"


def test_the_dashboard_reports_its_health(rig):
    reports: list[Health] = []
    rig.probe.subscribe(keys.health(SITE, "dashboard"), Health, lambda k, m: reports.append(m))
    rig.net.run_for(1.05)
    assert reports and {"clients", "frames_sent", "versions_skipped"} <= set(reports[-1].extra)
