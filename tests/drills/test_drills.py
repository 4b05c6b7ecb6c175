"""Fault drills (`deploy/test.sh -m drill`): what happens to a live stack when a process dies, freezes or is
flooded — detection time, what keeps working, what is lost; each figure is printed for the closing report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common import keys
from common.messages import AffectEstimate, Health
from tests.integration.harness import REPO, free_port, wait_until

pytestmark = pytest.mark.drill
PROFILE = str(Path(__file__).with_name("profiles") / "router_estimator.toml")


def _pid_of(text: str) -> int:
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if text in cmd and "pytest" not in cmd:
                return int(entry.name)
    raise LookupError(text)


def test_a_killed_service_is_restarted_by_the_supervisor_and_its_stream_resumes(tmp_path):
    port = free_port()
    argv = [sys.executable, "-m", "services.cli", "up", "--profile", PROFILE, "--for", "25", "--port", str(port),
            "--runs-dir", str(tmp_path)]  # fmt: skip
    up = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    from common.bus import open_zenoh
    from common.config import BusConfig

    time.sleep(6.0)
    with open_zenoh(BusConfig(site="drill", connect=[f"tcp/127.0.0.1:{port}"])) as bus:
        seen: list[float] = []
        bus.subscribe(keys.affect("drill", "*"), AffectEstimate, lambda k, m: seen.append(time.monotonic()))
        wait_until(lambda: len(seen) > 10, 20, "estimates before the kill")
        os.kill(_pid_of("services.cli estimator"), signal.SIGKILL)
        t_kill = time.monotonic()
        wait_until(lambda: seen and seen[-1] > t_kill + 0.5, 30, "estimates after the restart")
        gap = min(t for t in seen if t > t_kill + 0.2) - t_kill
    out, _ = up.communicate(timeout=60)
    assert up.returncode == 0, out
    assert "restarted estimator (exit code -9; restart 1 of 5)" in out
    summary = json.loads(next(tmp_path.glob("*/summary.json")).read_text())
    assert summary["restarts"] == {"estimator": 1}
    print(f"drill: estimator killed → estimates back after {gap:.1f} s")


def test_a_frozen_service_loses_its_liveliness_within_the_lease(site):
    site.start_router()
    frozen = site.spawn("estimator", [sys.executable, "-m", "services.cli", "estimator", *site.service_args()])
    with site.bus() as bus:
        token = keys.liveliness(site.name, "estimator")
        wait_until(lambda: token in bus.alive(keys.liveliness(site.name, "*")), 30, "the estimator's token")
        gone = []
        bus.watch_liveliness(token, lambda k, alive: None if alive else gone.append(time.monotonic()))
        t0 = time.monotonic()
        frozen.popen.send_signal(signal.SIGSTOP)
        try:
            wait_until(lambda: gone, 10, "the frozen service's token to vanish")
        finally:
            frozen.popen.send_signal(signal.SIGCONT)
        detected = gone[0] - t0
        assert detected < 3.0  # the lease is 1 s in the test configs (bus.lease_ms = 1000)
        print(f"drill: SIGSTOP detected after {detected:.2f} s (lease 1.0 s)")


def test_a_flood_of_malformed_payloads_is_counted_and_the_service_keeps_working(site):
    site.start_router()
    site.spawn("estimator", [sys.executable, "-m", "services.cli", "estimator", *site.service_args()])
    with site.bus() as bus:
        health: dict = {}
        estimates: list[float] = []
        bus.subscribe(keys.health(site.name, "estimator"), Health, lambda k, m: health.__setitem__("h", m))
        bus.subscribe(keys.affect(site.name, "*"), AffectEstimate, lambda k, m: estimates.append(time.monotonic()))
        wait_until(lambda: health.get("h"), 30, "estimator health")
        junk_keys = [keys.ppg(site.name, "left"), keys.imu(site.name, "right", "acc"), keys.radar(site.name),
                     keys.face_frame(site.name), keys.sensor_status(site.name, "x")]  # fmt: skip
        t0 = time.monotonic()
        n = 100_000
        for i in range(n):
            bus.publish_raw(
                junk_keys[i % len(junk_keys)], "application/msgpack;PpgBatch/v1", b"\xc1" * (i % 50), reliable=False
            )
        sent_s = time.monotonic() - t0
        wait_until(
            lambda: sum(health["h"].decode_errors.values()) + sum(health["h"].drops.values()) > 1000,
            30,
            "counted garbage",
        )
        before = len(estimates)
        wait_until(lambda: len(estimates) > before + 10, 10, "estimates during and after the flood")
        h = health["h"]
        print(f"drill: {n} malformed payloads in {sent_s:.1f} s → {sum(h.decode_errors.values())} counted undecodable, "
              f"{sum(h.drops.values())} dropped; estimates kept flowing")  # fmt: skip
