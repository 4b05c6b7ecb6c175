"""Live arm-controller benchmark over real Zenoh: relay rate and jitter per pair, assist latency, memory.

A router and the arm controller (`python -m services.arm_controller --config deploy/config/arm_controller.toml`)
run as subprocesses on a free loopback port, the way tests/integration/harness.py starts services. This
process plays the four simulated arms (`SimArmPeer`, 200 Hz, masters moving with an operator's hand) and
watches the bus: the relay rate is the rate of the slave joint targets the simulated arms receive (from the
controller's send stamps, so transport jitter does not blur it; jitter is given as sent and as received); the assist
latency is AssistRequest published → the episode's first trajectory JointCommand received, both on this
process's clock.

Run with `python -m services.arm_controller.bench_live [episodes]`; prints the result as JSON.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig
from common.messages import AssistEvent, AssistRequest, ControlMode, Health, JointCommand
from common.runtime import LiveContext
from common.runtime.health import peak_rss_bytes
from services.arm_controller.drivers.sim import ServoArm, SimArmPeer
from services.bench.loopback import free_port, wait_for_port

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "deploy/config/arm_controller.toml"
PAIRS = ("left", "right")
RELAY_HZ_TARGET = 200.0
ASSIST_LATENCY_P99_TARGET_MS = 30.0
RSS_BUDGET_MB = 250.0  # DESIGN.md §7
Q_HOME = [0.0, 1.72, -1.04, 0.0, 0.98, 0.0]  # gripper down, TCP at (0.30, 0, 0.05) m
OBJECTS = ([0.28, 0.05, 0.0], [0.27, -0.04, 0.0])  # alternate targets: every episode moves the arm
OFFSET = [0.0, 0.0, 0.06]


def _wait(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.002)
    raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")


class _Watcher:
    """What this process sees on the bus, stamped with its monotonic clock on arrival."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.relay: dict[str, list[tuple[int, int]]] = {p: [] for p in PAIRS}  # (sent t_ns, arrival)
        self.first_assist: dict[str, int] = {}
        self.modes: dict[str, str] = {}
        self.events: dict[str, list[tuple[str, str]]] = {}
        self.health: Health | None = None

    def on_target(self, _key: str, cmd: JointCommand) -> None:
        if cmd.q:
            self.relay[cmd.pair].append((cmd.t_ns, time.monotonic_ns()))

    def on_command(self, _key: str, cmd: JointCommand) -> None:
        if cmd.source == "assist" and cmd.episode_id not in self.first_assist:
            self.first_assist[cmd.episode_id] = time.monotonic_ns()

    def on_mode(self, _key: str, m: ControlMode) -> None:
        self.modes[m.pair] = m.mode

    def on_event(self, _key: str, e: AssistEvent) -> None:
        if e.source == "arm_controller":
            self.events.setdefault(e.episode_id, []).append((e.state, e.reason))

    def ended(self, episode: str) -> tuple[str, str] | None:
        return next((ev for ev in self.events.get(episode, ()) if ev[0] in ("completed", "aborted", "refused")), None)

    def on_health(self, _key: str, h: Health) -> None:
        self.health = h


def _relay_figures(targets: list[tuple[int, int]]) -> dict[str, float]:
    """Rate from the controller's send stamps (cycle timing, not transport); jitter both sent and received."""
    sent, arrived = (np.asarray(col, dtype=np.int64) for col in zip(*targets, strict=True))
    sent_ms, arrived_ms = np.diff(sent) / 1e6, np.diff(arrived) / 1e6
    return {
        "hz": round(float((len(sent) - 1) / ((sent[-1] - sent[0]) / 1e9)), 2),
        "sent_interval_std_ms": round(float(sent_ms.std()), 3),
        "interval_std_ms": round(float(arrived_ms.std()), 3),
        "interval_p99_ms": round(float(np.percentile(arrived_ms, 99)), 3),
        "interval_max_ms": round(float(arrived_ms.max()), 3),
    }


def run_benchmark(episodes: int = 20, relay_s: float = 3.0) -> dict:
    """Relay rate and jitter per pair over `relay_s`, then `episodes` assists alternating between the pairs."""
    site = f"armbench{os.getpid()}"
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    common = ["--set", f"bus.site={site!r}", "--set", "bus.lease_ms=1000"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory() as tmp:
        logs = Path(tmp)

        def spawn(name: str, argv: list[str]) -> subprocess.Popen:
            with (logs / f"{name}.log").open("wb") as log:  # the child keeps its own handle
                p = subprocess.Popen(
                    argv, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
                )
            procs.append(p)
            return p

        router_args = ["router", *common, "--set", f'bus.listen=["{endpoint}"]']
        spawn("router", [sys.executable, "-m", "services.cli", *router_args])
        wait_for_port(port)
        bus = open_zenoh(BusConfig(site=site, connect=[endpoint], listen=["tcp/127.0.0.1:0"], lease_ms=1000))
        ctx = LiveContext(bus, "sim_arms")
        arms = {(p, r): ServoArm(q=np.array(Q_HOME), hand=r == "master") for p in PAIRS for r in ("master", "slave")}
        arms[("right", "master")].hand_dq = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])  # a hand that drifts
        SimArmPeer(ctx, arms, 0.005)
        loop = threading.Thread(target=ctx.run, name="sim-arms", daemon=True)
        loop.start()
        w = _Watcher()
        bus.subscribe(keys.sim_arm_target(site, "*", "slave"), JointCommand, w.on_target)
        bus.subscribe(keys.joint_command(site, "*", "*"), JointCommand, w.on_command)
        bus.subscribe(keys.control_mode(site, "*"), ControlMode, w.on_mode)
        bus.subscribe(keys.assist_episode(site, "*"), AssistEvent, w.on_event)
        bus.subscribe(keys.health(site, "arm_controller"), Health, w.on_health)
        ctl_args = ["--config", str(CONFIG), *common, "--set", f'bus.connect=["{endpoint}"]']
        ctl_args += ["--set", "runtime.health_period_s=0.5", "--set", "relay.ramp_s=0.1"]
        ctl = spawn("arm_controller", [sys.executable, "-m", "services.arm_controller", *ctl_args])
        try:
            _wait(lambda: all(w.modes.get(p) == "manual" for p in PAIRS), 60.0, "both pairs in manual relay")
            for p in PAIRS:
                w.relay[p].clear()
            time.sleep(relay_s)
            relay = {p: _relay_figures(list(w.relay[p])) for p in PAIRS}
            latencies_ms: list[float] = []
            unfinished: list[str] = []
            for i in range(episodes):
                pair, episode = PAIRS[i % 2], f"bench{i}"
                _wait(lambda pair=pair: w.modes.get(pair) == "manual", 10.0, f"pair {pair} back in manual")
                now = time.time_ns()
                req = AssistRequest(
                    t_ns=now,
                    episode_id=episode,
                    pair=pair,
                    object_name="red_block",
                    p_object=OBJECTS[(i // 2) % 2],
                    target_t_ns=now,
                    approach_offset=OFFSET,
                    policy="bench",
                )
                t0 = time.monotonic_ns()
                bus.publish(keys.assist_request(site, pair), req)
                t1 = _wait(lambda e=episode: w.first_assist.get(e), 5.0, f"the first command of {episode}")
                latencies_ms.append((t1 - t0) / 1e6)
                end = _wait(lambda e=episode: w.ended(e), 10.0, f"{episode} to end")
                if end[0] != "completed":
                    unfinished.append(f"{episode}: {end[0]}: {end[1]}")
            _wait(lambda: w.health is not None, 5.0, "a health report")
            peak_rss = peak_rss_bytes(ctl.pid)
            health = w.health
        except TimeoutError as exc:
            tail = (logs / "arm_controller.log").read_text(errors="replace")[-2000:]
            raise TimeoutError(f"{exc}; arm_controller log:\n{tail}") from None
        finally:
            for p in reversed(procs):
                p.terminate()
            for p in reversed(procs):
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            ctx.stop()
            loop.join(2.0)
            bus.close()
    lat = np.asarray(latencies_ms)
    relay_min = min(relay[p]["hz"] for p in PAIRS)
    p99 = float(np.percentile(lat, 99))
    peak_mb = peak_rss / 2**20
    return {
        "relay_hz": {p: relay[p]["hz"] for p in PAIRS},
        "relay_hz_min": relay_min,
        "relay_jitter_ms": {p: relay[p]["interval_std_ms"] for p in PAIRS},  # as received by the arms
        "relay_send_jitter_ms": {p: relay[p]["sent_interval_std_ms"] for p in PAIRS},  # the control cycle
        "relay_interval_p99_ms": max(relay[p]["interval_p99_ms"] for p in PAIRS),
        "relay_interval_max_ms": max(relay[p]["interval_max_ms"] for p in PAIRS),
        "assist_episodes": len(lat),
        "assist_not_completed": unfinished,
        "assist_latency_p50_ms": round(float(np.percentile(lat, 50)), 3),
        "assist_latency_p99_ms": round(p99, 3),
        "assist_latency_max_ms": round(float(lat.max()), 3),
        "peak_rss_bytes": peak_rss,
        "peak_rss_mb": round(peak_mb, 1),
        "cpu_percent": health.cpu_percent,
        "cycle_p99_ms": health.extra.get("cycle_p99_ms"),
        "targets": {
            "relay_hz_min": f">= {RELAY_HZ_TARGET:g}",
            "assist_latency_p99_ms": f"<= {ASSIST_LATENCY_P99_TARGET_MS:g}",
            "peak_rss_mb": f"<= {RSS_BUDGET_MB:g}",
        },
        "meets_targets": bool(
            relay_min >= RELAY_HZ_TARGET and p99 <= ASSIST_LATENCY_P99_TARGET_MS and peak_mb <= RSS_BUDGET_MB
        ),
    }


if __name__ == "__main__":
    print(json.dumps(run_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 20), indent=2))


def run_arm_benchmark() -> dict:
    """`asa bench arm`: IK + trajectory planning, then relay rate and assist latency over Zenoh."""
    from services.arm_controller.bench import run_planning_benchmark

    planning = run_planning_benchmark()
    live = run_benchmark()
    return {
        "plan_p50_ms": planning["plan_p50_ms"],
        "plan_p99_ms": planning["plan_p99_ms"],
        "ik_p99_ms": planning["ik_p99_ms"],
        **live,
    }
