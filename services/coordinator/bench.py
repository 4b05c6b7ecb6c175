"""`asa bench coordinator`: affect estimate → assist request latency over real Zenoh, and the coordinator's RSS.

The coordinator runs live (`python -m services.coordinator`, i.e. run_live) in a subprocess that connects to
this process's Zenoh session. This process plays the estimator, the experimenter console, the perception box
(a queryable answering TargetQuery with a fresh target) and the arm controller (liveliness token; it answers
each AssistRequest with accepted then completed, so the pair is free for the next episode). The trigger runs
with H = 0 and C = 0, so every adverse estimate opens an episode; one estimate is in flight at a time.

Figures: `latency_*_ms` from publishing an estimate to the AssistRequest arriving back here (two Zenoh hops,
the coordinator's loop, the perception query round trip: an upper bound of estimate arrival → request sent);
`created_p99_ms` from the estimate's t_ns to the request's t_ns (stamped when the coordinator built it, same
host clock); `handler_p99_us` the same path in process on the in-process bus; `peak_rss_bytes` of the
coordinator process.

CPU (DESIGN.md §7 budget: 5 % of a core): `cpu_percent_idle` of a coordinator in a trial with nothing arriving
(the baseline), and `cpu_percent_arms_affect` / `cpu_percent_arms_geometry` with the four arms' ArmState
streams arriving at the drivers' 100 Hz during a group C (affect) and a group B (geometry) trial. Only the
geometry policy reads arm states: the coordinator subscribes to the slaves' while it runs, thinned to
`geometry.arm_rate_hz`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO

import numpy as np

from common import keys
from common.bus import InProcNetwork, open_zenoh
from common.config import BusConfig, load_config
from common.labels import AFFECT_STATES, PAIRS
from common.messages import (
    AffectEstimate,
    ArmState,
    AssistEvent,
    AssistRequest,
    ModalityAvailability,
    TargetQuery,
    TargetReply,
    TaskEvent,
)
from common.runtime import start_batch
from common.runtime.health import cpu_seconds
from common.time import wall_ns
from services.bench.loopback import free_port, stop_child, wait_alive
from services.coordinator.config import CoordinatorConfig
from services.coordinator.node import Coordinator

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "deploy" / "config" / "coordinator.toml"
SITE = "bench"
OBJECT, PAIR = "red_block", "left"
TARGETS = {
    "latency_p99_ms": ("<=", 5.0),
    "peak_rss_bytes": ("<=", 150e6),
    "cpu_percent_arms_affect": ("<=", 5.0),
    "cpu_percent_arms_geometry": ("<=", 5.0),
}
ARM_HZ = 100.0  # the PiPER drivers' state rate
BENCH_OVERRIDES = ["affect.hold_s=0.0", "affect.cooldown_s=0.0"]  # every adverse estimate fires


def _estimate(t_ns: int) -> AffectEstimate:
    p = [0.0] * len(AFFECT_STATES)
    p[AFFECT_STATES.index("stressed")], p[AFFECT_STATES.index("focused")] = 0.9, 0.1
    every = ModalityAvailability(face=True, physio=True, motion_left=True, motion_right=True)
    return AffectEstimate(
        t_ns=t_ns,
        operator="bench",
        p_states=p,
        r_categories=[0.0, 0.1, 0.9],
        p_adverse=0.9,
        state="stressed",
        category="adverse",
        availability=every,
        available=True,
        model_id="bench",
    )


def _trial_events(t_ns: int, group: str = "C") -> list[TaskEvent]:
    trial = {"participant": "bench", "group": group, "task": 1, "trial": 1}
    return [
        TaskEvent(t_ns=t_ns, kind="start", **trial),
        TaskEvent(t_ns=t_ns, kind="subgoal", subgoal="pick", object_name=OBJECT, pair=PAIR, **trial),
    ]


def _target_reply(query: TargetQuery | None) -> TargetReply:
    now = wall_ns()
    return TargetReply(
        t_ns=now, object_name=OBJECT, pair=PAIR, ok=True, p_base=[0.25, 0.05, 0.02], target_t_ns=now, age_s=0.0
    )


def _percentiles(values_ns: list[int], scale: float) -> tuple[float, float, float]:
    a = np.asarray(values_ns, dtype=float) / scale
    return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


class _ScriptedPeers:
    """Perception and arm controller in this process, on the benchmark's own Zenoh session."""

    def __init__(self, bus):
        self.bus = bus
        self.requested = threading.Event()
        self.ended = threading.Event()
        self.arrival_ns = 0
        self.request: AssistRequest | None = None
        bus.queryable(keys.target_query(SITE, OBJECT, PAIR), TargetQuery, lambda _k, q: _target_reply(q))
        bus.subscribe(keys.assist_request(SITE, PAIR), AssistRequest, self._on_request)
        bus.subscribe(keys.assist_episode(SITE, PAIR), AssistEvent, self._on_episode)
        for service in ("perception", "arm_controller"):
            bus.liveliness_token(keys.liveliness(SITE, service))

    def _on_request(self, _key: str, req: AssistRequest) -> None:
        self.arrival_ns = time.perf_counter_ns()
        self.request = req
        self.requested.set()
        for state in ("accepted", "completed"):
            ev = AssistEvent(t_ns=wall_ns(), episode_id=req.episode_id, pair=PAIR, state=state, source="arm_controller")
            self.bus.publish(keys.assist_episode(SITE, PAIR), ev)

    def _on_episode(self, _key: str, ev: AssistEvent) -> None:
        if ev.source == "coordinator" and ev.state in ("completed", "aborted", "refused"):
            self.ended.set()


def _spawn_coordinator(endpoint: str, log: IO[bytes]) -> subprocess.Popen:
    sets = [f"bus.site={SITE!r}", f'bus.connect=["{endpoint}"]', 'bus.listen=["tcp/127.0.0.1:0"]', *BENCH_OVERRIDES]
    argv = [sys.executable, "-m", "services.coordinator", "--config", str(CONFIG)]
    for s in sets:
        argv += ["--set", s]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(argv, cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)


def _measure(bus, peers: _ScriptedPeers, n: int, warmup: int) -> tuple[list[int], list[int], int]:
    """(publish → request arrival ns, estimate t_ns → request t_ns, estimates that got no episode)."""
    for ev in _trial_events(wall_ns()):
        bus.publish(keys.task_events(SITE), ev)
    time.sleep(0.2)
    e2e, created, lost = [], [], 0
    for i in range(warmup + n):
        peers.requested.clear()
        peers.ended.clear()
        t_ns = wall_ns()
        t0 = time.perf_counter_ns()
        bus.publish(keys.affect(SITE, "bench"), _estimate(t_ns))
        if not peers.requested.wait(1.0) or not peers.ended.wait(1.0):
            lost += 1
            continue
        if i >= warmup and peers.request is not None:
            e2e.append(peers.arrival_ns - t0)
            created.append(peers.request.t_ns - t_ns)
    return e2e, created, lost


def over_zenoh(n: int = 400, warmup: int = 30) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = open_zenoh(BusConfig(site=SITE, connect=[], listen=[endpoint]))
    peers = _ScriptedPeers(bus)
    e2e, created, lost, started = [], [], 0, False
    with tempfile.TemporaryFile() as log:
        proc = _spawn_coordinator(endpoint, log)
        try:
            started = wait_alive(bus, keys.liveliness(SITE, "coordinator"), 30.0)
            if started:
                time.sleep(0.5)  # the coordinator's subscriptions reach this session
                e2e, created, lost = _measure(bus, peers, n, warmup)
        finally:
            rss = stop_child(proc)
            bus.close()
        if not started:
            log.seek(0)
            tail = log.read()[-3000:].decode(errors="replace")
            raise RuntimeError(f"the coordinator's liveliness token did not appear within 30 s:\n{tail}")
    if not e2e:
        raise RuntimeError(f"no assist request arrived from the coordinator ({lost} estimates lost)")
    p50, p99, worst = _percentiles(e2e, 1e6)
    return {
        "latency_p50_ms": round(p50, 3),
        "latency_p99_ms": round(p99, 3),
        "latency_max_ms": round(worst, 3),
        "created_p99_ms": round(_percentiles(created, 1e6)[1], 3),
        "samples": len(e2e),
        "lost": lost,
        "peak_rss_bytes": rss,
    }


def _arm_state(pair: str, role: str) -> ArmState:
    q = [0.0, 1.72, -1.04, 0.0, 0.98, 0.0]
    return ArmState(t_ns=wall_ns(), pair=pair, role=role, q=q, dq=[0.0] * 6, gripper_m=0.04, mode="", enabled=True)


def _cpu_percent(group: str, arms: bool, seconds: float) -> float:
    """The live coordinator's CPU in a trial of `group`, over `seconds`, with the arms' states arriving or not."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = open_zenoh(BusConfig(site=SITE, connect=[], listen=[endpoint]))
    _ScriptedPeers(bus)
    publishers = [
        (bus.publisher(keys.arm_state(SITE, pair, role), ArmState), pair, role)
        for pair in PAIRS
        for role in ("master", "slave")
    ]
    with tempfile.TemporaryFile() as log:
        proc = _spawn_coordinator(endpoint, log)
        try:
            if not wait_alive(bus, keys.liveliness(SITE, "coordinator"), 30.0):
                raise RuntimeError("the coordinator's liveliness token did not appear within 30 s")
            time.sleep(0.5)
            for ev in _trial_events(wall_ns(), group):
                bus.publish(keys.task_events(SITE), ev)
            period, start, cpu0, k = 1.0 / ARM_HZ, time.monotonic(), None, 0
            settle = 1.0  # the policy's subscriptions reach this session; then the measured stretch
            while (elapsed := time.monotonic() - start) < settle + seconds:
                if cpu0 is None and elapsed >= settle:
                    cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
                if arms:
                    for pub, pair, role in publishers:
                        pub.put(_arm_state(pair, role))
                k += 1
                time.sleep(max(0.0, start + k * period - time.monotonic()))
            used, wall = cpu_seconds(proc.pid) - cpu0, time.monotonic() - t0
        finally:
            stop_child(proc)
            bus.close()
    return round(100.0 * used / wall, 2)


def cpu_load(seconds: float = 10.0) -> dict:
    """The coordinator's CPU with nothing arriving, and under the arms' streams in an affect and a geometry trial."""
    return {
        "cpu_percent_idle": _cpu_percent("C", False, seconds),
        "cpu_percent_arms_affect": _cpu_percent("C", True, seconds),
        "cpu_percent_arms_geometry": _cpu_percent("B", True, seconds),
    }


def in_process(n: int = 2000) -> dict:
    """The same path with the in-process bus: dispatch, trigger, query, request and events, no network."""
    cfg = load_config(CONFIG, CoordinatorConfig, BENCH_OVERRIDES)
    net = InProcNetwork(SITE)
    peer = net.session()
    peer.queryable(keys.target_query(SITE, OBJECT, PAIR), TargetQuery, lambda _k, q: _target_reply(q))
    for service in ("perception", "arm_controller"):
        peer.liveliness_token(keys.liveliness(SITE, service))
    requests: list[AssistRequest] = []
    peer.subscribe(keys.assist_request(SITE, PAIR), AssistRequest, lambda _k, r: requests.append(r))
    svc = start_batch(Coordinator, cfg, net)
    for ev in _trial_events(net.clock.now_ns()):
        peer.publish(keys.task_events(SITE), ev)
    net.run_for(0.0)
    times = []
    for _ in range(n):
        net.run_for(0.1)
        t0 = time.perf_counter_ns()
        peer.publish(keys.affect(SITE, "bench"), _estimate(net.clock.now_ns()))
        net.run_for(0.0)
        times.append(time.perf_counter_ns() - t0)
        last = requests[-1]
        done = AssistEvent(
            t_ns=net.clock.now_ns(), episode_id=last.episode_id, pair=PAIR, state="completed", source="arm_controller"
        )
        peer.publish(keys.assist_episode(SITE, PAIR), done)
        net.run_for(0.0)
    svc.close()
    if len(requests) != n:
        raise RuntimeError(f"{n} adverse estimates gave {len(requests)} assist requests in process")
    return {"handler_p99_us": round(_percentiles(times, 1e3)[1], 1)}


def run_benchmark(n: int = 400, cpu_s: float = 10.0) -> dict:
    """Every figure, with `n` timed episodes over Zenoh and 5·n in process, and `cpu_s` per CPU measurement."""
    return {**over_zenoh(n), **in_process(5 * n), **cpu_load(cpu_s)}


if __name__ == "__main__":
    import json

    print(json.dumps(run_benchmark(), indent=2))
