"""The dashboard in a real headless Chromium, fed over a local Zenoh bus: the banner is up within 200 ms of an
episode's start and end, the timelines follow the estimates, and the stop button publishes an OperatorStop."""

from __future__ import annotations

import importlib.util
import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Iterator

import pytest

from common import keys
from common.bus import Mode
from common.messages import ControlMode, OperatorStop
from tests.dashboard.live import SITE, LiveDashboard, live_dashboard
from tests.dashboard.samples import S, camera_frame, display, episode, estimate, task
from tests.integration.harness import wait_until

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--disable-quic",
]  # fmt: skip
BANNER_BUDGET_MS = 200.0

pytestmark = [
    pytest.mark.skipif(not os.access(CHROMIUM, os.X_OK), reason=f"{CHROMIUM} is missing (apt-get install chromium)"),
    pytest.mark.skipif(
        importlib.util.find_spec("playwright") is None, reason="playwright is missing (pip install playwright)"
    ),
]


@pytest.fixture
def dash() -> Iterator[LiveDashboard]:
    with live_dashboard(["camera.fps=20.0", "view.banner_linger_s=30.0"]) as d:
        yield d


@pytest.fixture
def browser() -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="asa-chromium-")
    try:
        with sync_playwright() as pw:
            # a persistent context is how Playwright gives Chromium a fresh --user-data-dir of our choosing
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True,
                viewport={"width": 1280, "height": 800},
            )  # fmt: skip
            try:
                yield context
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def _now_ns() -> int:
    return time.time_ns()


def _open(browser, url: str):
    page = browser.new_page()
    page.goto(url)
    page.wait_for_function("window.asa && window.asa.connected && window.asa.frames > 0", timeout=10_000)
    return page


def _banner_latency_ms(page, bus, ev, phase: str) -> float:
    """Publishes `ev` and returns how long until the page put its banner phase on screen (epoch ms both)."""
    t_pub_ms = time.time() * 1e3
    bus.publish(keys.assist_episode(SITE, ev.pair), ev)
    js = f"window.asa.bannerLog.find(b => b.episode_id === {ev.episode_id!r} && b.phase === {phase!r})"
    page.wait_for_function(f"!!({js})", timeout=5_000)
    return page.evaluate(f"({js}).t_dom") - t_pub_ms


def _one_episode(page, bus, eid: str) -> list[float]:
    """Start, take-over and end of one episode: the banner latency of each, ms."""
    out = [_banner_latency_ms(page, bus, episode(_now_ns(), eid, "triggered", "p_adverse > θ for 1 s"), "starting")]
    bus.publish(keys.operator_display(SITE), display(_now_ns(), eid, "assist", "Moving the gripper above red_block."))
    out.append(_banner_latency_ms(page, bus, episode(_now_ns(), eid, "running", "trajectory running"), "active"))
    out.append(_banner_latency_ms(page, bus, episode(_now_ns(), eid, "completed", "completed"), "ended"))
    return out


def test_operator_sees_the_banner_within_200_ms_and_the_stop_button_reaches_the_bus(dash, browser, tmp_path):
    bus = dash.bus
    stops: list[OperatorStop] = []
    bus.subscribe(keys.operator_stop(SITE), OperatorStop, lambda k, m: stops.append(m), mode=Mode.FIFO)
    page = _open(browser, dash.url)
    for seq in range(1, 4):
        bus.publish(keys.sim_rgbd_camera(SITE, "overhead"), camera_frame(_now_ns(), seq))
        time.sleep(0.06)
    page.wait_for_function("document.getElementById('camera').naturalWidth === 320", timeout=5_000)

    # warm-up: the test's first publish on a key declares its Zenoh publisher; not part of the dashboard's latency
    _banner_latency_ms(page, bus, episode(_now_ns(), "warm-up", "triggered", "warm-up"), "starting")
    _banner_latency_ms(page, bus, episode(_now_ns(), "warm-up", "refused", "warm-up"), "ended")
    latencies = []
    for i in range(5):
        latencies += _one_episode(page, bus, f"P01-t2r1-e{i + 1}")
    median, worst = statistics.median(latencies), max(latencies)
    print(f"banner latency ms: median {median:.1f}, max {worst:.1f}", [round(x) for x in latencies])
    assert max(latencies) <= BANNER_BUDGET_MS, f"banner latencies (ms): {[round(x, 1) for x in latencies]}"

    banner = page.locator("#banners .banner")
    assert banner.count() == 1 and "left arm" in banner.inner_text().lower()
    assert "you have control" in banner.inner_text().lower()

    eid = "P01-t2r1-e9"
    bus.publish(keys.assist_episode(SITE, "right"), episode(_now_ns(), eid, "running", "running", pair="right"))
    text = "Assist on the right arm: moving the gripper above test_tube_2. Keep a light grip; the master arm moves."
    bus.publish(keys.operator_display(SITE), display(_now_ns(), eid, "assist", text, pair="right"))
    page.wait_for_function("document.querySelectorAll('#banners .banner').length === 2", timeout=5_000)
    page.screenshot(path=str(tmp_path / "operator.png"))

    page.click("#stop")
    wait_until(lambda: any(s.active for s in stops), 5, "the dashboard's OperatorStop on the bus")
    assert (stops[0].source, stops[0].active) == ("dashboard", True)
    page.wait_for_selector("#stop-overlay.on", timeout=5_000)  # the dashboard hears its own stop back
    page.click("#release")
    wait_until(lambda: len(stops) >= 2, 5, "the release on the bus")
    assert (stops[1].source, stops[1].active) == ("dashboard", False)
    page.wait_for_selector("#stop-overlay.on", state="detached", timeout=5_000)


def test_experimenter_timelines_follow_the_estimates(dash, browser, tmp_path):
    bus = dash.bus
    page = _open(browser, dash.url + "experimenter")
    t0 = _now_ns()
    bus.publish(keys.task_events(SITE), task(t0, "start"))
    for i in range(30):  # 3 s at 10 Hz, p_adverse climbing over θ
        bus.publish(keys.affect(SITE, "P01"), estimate(t0 + i * S // 10, min(0.95, 0.1 + 0.03 * i)))
        time.sleep(0.01)
    page.wait_for_function("window.asa.points.length === 30", timeout=5_000)
    first = page.evaluate("window.asa.frames")
    t1 = t0 + 3 * S
    bus.publish(keys.assist_episode(SITE, "left"), episode(t1, "P01-t2r1-e1", "running", "adverse held 1 s"))
    bus.publish(keys.task_events(SITE), task(t1, "progress", progress=0.45, subgoal="tube 2"))
    mode = ControlMode(t_ns=t1, pair="left", mode="assist", reason="episode P01-t2r1-e1", episode_id="P01-t2r1-e1")
    bus.publish(keys.control_mode(SITE, "left"), mode)
    for i in range(10):
        bus.publish(keys.affect(SITE, "P01"), estimate(t1 + i * S // 10, 0.2))
        time.sleep(0.01)
    page.wait_for_function("window.asa.points.length === 40", timeout=5_000)
    assert page.evaluate("window.asa.frames") > first
    last = page.evaluate("window.asa.points[window.asa.points.length - 1]")
    assert last[2] == 0.2 and len(last) == 4 + 7 + 3
    page.wait_for_function("window.asa.view.trial.progress === 0.45", timeout=5_000)
    assert page.locator("#shares [data-category=adverse]").get_attribute("data-share") not in (None, "0")
    assert page.locator("#episodes").inner_text().count("P01-t2r1-e1") == 1
    page.wait_for_function("document.getElementById('modes-table').innerText.includes('assist')", timeout=5_000)
    page.wait_for_function("document.getElementById('services').innerText.includes('dashboard')", timeout=5_000)
    painted = page.evaluate(
        """() => { const c = document.getElementById('chart-adverse');
                   const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                   let n = 0; for (let i = 3; i < d.length; i += 4) n += d[i] > 0; return n; }"""
    )
    assert painted > 1000, "the p_adverse chart is blank"
    page.screenshot(path=str(tmp_path / "experimenter.png"), full_page=True)
