"""The foundation over real Zenoh: a router and services as subprocesses on a free loopback port."""

from __future__ import annotations

import signal
import subprocess
import threading
import time

import pytest
import zenoh

from common import keys
from common.bus import Mode
from common.messages import Health, TaskEvent
from tests.integration.echo_service import ping_key, pong_key
from tests.integration.harness import wait_until


def _health_watch(bus, site: str, service: str) -> dict:
    latest: dict = {}
    bus.subscribe(keys.health(site, service), Health, lambda k, m: latest.__setitem__("h", m))
    return latest


def test_two_services_exchange_typed_messages_through_the_router(site):
    site.start_router()
    site.start_echo("ponger")
    site.start_echo("pinger")
    with site.bus() as bus:
        pinger = _health_watch(bus, site.name, "pinger")
        wait_until(lambda: pinger.get("h") and pinger["h"].extra["pongs"] >= 5, 20, "pongs at the pinger")
        h = pinger["h"]
        assert h.service == "pinger" and h.rss_bytes > 0
        assert h.decode_errors == {}


def test_liveliness_disappears_when_a_service_is_killed(site):
    site.start_router()
    ponger = site.start_echo("ponger")
    with site.bus() as bus:
        token = keys.liveliness(site.name, "ponger")
        gone = threading.Event()
        bus.watch_liveliness(token, lambda k, alive: None if alive else gone.set())
        wait_until(lambda: token in bus.alive(keys.liveliness(site.name, "*")), 20, "ponger's token")
        t0 = time.monotonic()
        ponger.popen.send_signal(signal.SIGKILL)
        assert gone.wait(5.0), "the token of a SIGKILLed service must vanish"
        assert time.monotonic() - t0 < 5.0
        assert token not in bus.alive(keys.liveliness(site.name, "*"))


def test_malformed_payloads_do_not_stop_the_subscriber(site):
    site.start_router()
    site.start_echo("ponger")
    with site.bus() as bus:
        pongs = []
        bus.subscribe(pong_key(site.name), TaskEvent, lambda k, m: pongs.append(m.trial))
        health = _health_watch(bus, site.name, "ponger")
        wait_until(lambda: health.get("h"), 20, "ponger health")
        key = ping_key(site.name)
        for junk in (b"", b"\xc1", b"\x93\x01\x02", b"x" * 5000):
            bus.publish_raw(key, "application/msgpack;TaskEvent/v1", junk)
        bus.publish_raw(key, "application/msgpack;Other/v9", b"\x80")
        wait_until(lambda: health["h"].decode_errors.get(key, 0) >= 5, 10, "decode errors counted by the ponger")
        for trial in range(3):
            bus.publish(key, TaskEvent(t_ns=1, participant="x", group="A", task=1, trial=trial, kind="progress"))
        wait_until(lambda: len(pongs) == 3, 10, "pongs after the garbage")
        assert pongs == [0, 1, 2]


def test_graceful_shutdown_closes_every_process_within_two_seconds(site):
    router = site.start_router()
    procs = [site.start_echo("ponger"), site.start_echo("pinger")]
    with site.bus() as bus:
        wait_until(lambda: len(bus.alive(keys.liveliness(site.name, "*"))) == 3, 20, "three tokens")
    for proc in [*procs, router]:
        t0 = time.monotonic()
        proc.popen.send_signal(signal.SIGTERM)
        try:
            code = proc.popen.wait(4.0)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{proc.name} still running 4 s after SIGTERM:\n{proc.tail()}") from None
        assert code == 0, proc.tail()
        assert time.monotonic() - t0 < 2.5, f"{proc.name} took {time.monotonic() - t0:.2f} s to stop"
        assert "stopped" in proc.tail()


def test_a_client_started_before_its_router_joins_once_the_router_is_up(site):
    from common.bus import open_zenoh
    from common.config import BusConfig

    opened: list[object] = []
    cfg = BusConfig(site=site.name, mode="client", connect=[site.endpoint], listen=[], connect_timeout_s=20.0)
    thread = threading.Thread(target=lambda: opened.append(open_zenoh(cfg)), daemon=True)
    thread.start()
    time.sleep(1.5)  # the client is trying a port nobody listens on yet
    assert not opened
    site.start_router()
    thread.join(25.0)
    assert opened, "the client gave up before the router came up"
    opened[0].close()
    late = BusConfig(site=site.name, mode="client", connect=["tcp/127.0.0.1:9"], listen=[], connect_timeout_s=0.5)
    t0 = time.monotonic()
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        open_zenoh(late)
    assert time.monotonic() - t0 < 10.0  # it gives up after its own timeout


def test_a_rate_limited_subscription_over_zenoh_takes_one_sample_of_a_burst_and_the_next_after_its_period(site):
    site.start_router()
    key = keys.task_events(site.name)
    with site.bus() as pub_bus, site.bus() as sub_bus:
        got: list[int] = []
        sub_bus.subscribe(key, TaskEvent, lambda k, m: got.append(m.trial), mode=Mode.FIFO, max_rate_hz=1.0)
        probe: list[int] = []
        sub_bus.subscribe(key, TaskEvent, lambda k, m: probe.append(m.trial), mode=Mode.FIFO)  # the same, unthinned

        def burst(first: int) -> None:
            for trial in range(first, first + 50):
                ev = TaskEvent(t_ns=1, participant="x", group="A", task=1, trial=trial, kind="progress")
                pub_bus.publish(key, ev)

        wait_until(lambda: (burst(0) or True) and probe, 10, "the subscriptions to reach the publisher")
        time.sleep(1.1)  # the bursts sent until then have arrived, and the rate limit's period has passed
        got.clear()
        n = len(probe)
        burst(1000)  # well under a second on loopback: one sample taken, 49 thinned
        wait_until(lambda: len(probe) == n + 50, 5, "the second burst")
        assert got == [1000]
        assert sub_bus.stats.snapshot()["thinned"].get(key, 0) >= 49
