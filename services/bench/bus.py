"""`asa bench bus`: typed publish→subscribe round trips over Zenoh against raw bytes on the same sessions.

This process (session A) and an echo peer subprocess (session B) connect peer to peer on loopback. Each
iteration sends one typed message (encoded by the Bus, decoded and re-published by B's Bus handler) and
one raw payload of the same size (echoed by a plain Zenoh callback on B's same session), interleaved so
drift hits both. Throughput: A publishes small typed messages as fast as it can; B decodes and counts.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import numpy as np

from common.bus import open_zenoh
from common.codec import encode
from common.config import BusConfig
from common.messages import ArmState, TargetReply
from common.runtime.health import peak_rss_bytes
from services.bench.loopback import free_port

PING_TYPED, PONG_TYPED = "asa/bench/ping/typed", "asa/bench/pong/typed"
PING_RAW, PONG_RAW = "asa/bench/ping/raw", "asa/bench/pong/raw"
FLOOD, COUNT = "asa/bench/flood", "asa/bench/count"

TARGETS = {"ratio_p50": ("<=", 1.2), "typed_msgs_per_s": (">=", 100_000)}


def _sample_msg(i: int) -> ArmState:
    q = [0.1 * j + 1e-3 * i for j in range(6)]
    return ArmState(t_ns=i, pair="left", role="slave", q=q, dq=[0.0] * 6, gripper_m=0.04, mode="manual", enabled=True)


def _stream_qos(zenoh) -> dict:
    """The QoS the Bus gives a stream message (ArmState), so raw and typed differ only in the typing."""
    return {"congestion_control": zenoh.CongestionControl.DROP, "priority": zenoh.Priority.DATA, "express": False}


def run_echo_peer(endpoint: str) -> None:
    """Session B: echoes typed pings through its Bus and raw pings through the bare session."""
    import zenoh

    bus = open_zenoh(BusConfig(site="bench", connect=[endpoint], listen=["tcp/127.0.0.1:0"]))
    pong = bus.publisher(PONG_TYPED, ArmState)
    bus.subscribe(PING_TYPED, ArmState, lambda _k, msg: pong.put(msg))
    raw_pub = bus.session.declare_publisher(PONG_RAW, **_stream_qos(zenoh))
    raw_sub = bus.session.declare_subscriber(PING_RAW, lambda s: raw_pub.put(s.payload))
    count = [0]
    bus.subscribe(FLOOD, ArmState, lambda _k, _m: count.__setitem__(0, count[0] + 1))
    bus.queryable(COUNT, None, lambda _k, _r: TargetReply(t_ns=count[0], object_name="", pair="", ok=True))
    print("ready", flush=True)
    sys.stdin.read()  # runs until the benchmark closes our stdin
    raw_sub.undeclare()
    bus.close()


def _round_trips(bus, n: int, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    got_typed, got_raw = threading.Event(), threading.Event()
    bus.subscribe(PONG_TYPED, ArmState, lambda _k, _m: got_typed.set())
    raw_sub = bus.session.declare_subscriber(PONG_RAW, lambda _s: got_raw.set())
    typed_pub = bus.publisher(PING_TYPED, ArmState)
    import zenoh

    raw_pub = bus.session.declare_publisher(PING_RAW, **_stream_qos(zenoh))
    payload = encode(_sample_msg(0))

    def once(put: Callable[[], None], got: threading.Event, what: str) -> float:
        got.clear()
        t0 = time.perf_counter_ns()
        put()
        if not got.wait(1.0):
            raise RuntimeError(f"{what} echo did not come back within 1 s")
        return (time.perf_counter_ns() - t0) / 1e3

    typed, raw = [], []
    for i in range(warmup + n):
        msg = _sample_msg(i)
        pair = [("typed", lambda m=msg: typed_pub.put(m), got_typed), ("raw", lambda: raw_pub.put(payload), got_raw)]
        if i % 2:  # alternate which goes first, so neither pays for the other's wake-ups
            pair.reverse()
        for what, put, got in pair:
            rtt = once(put, got, what)
            if i >= warmup:
                (typed if what == "typed" else raw).append(rtt)
    raw_sub.undeclare()
    return np.array(typed), np.array(raw)


def _throughput(bus, seconds: float) -> tuple[float, float]:
    pub = bus.publisher(FLOOD, ArmState)
    msgs = [_sample_msg(i) for i in range(1000)]
    sent = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for m in msgs:
            pub.put(m)
        sent += len(msgs)
    elapsed = time.perf_counter() - t0
    time.sleep(0.3)  # let the tail drain
    replies = bus.query(COUNT, None, TargetReply, timeout_s=2.0)
    received = replies[0][1].t_ns if replies else 0
    return received / elapsed, sent / elapsed


def run_benchmark(n: int = 2000, flood_s: float = 1.5) -> dict:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    bus = open_zenoh(BusConfig(site="bench", connect=[], listen=[endpoint]))
    peer = subprocess.Popen(
        [sys.executable, "-m", "services.bench.bus", "--echo-peer", endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        if peer.stdout.readline().strip() != "ready":
            raise RuntimeError("bench echo peer failed to start")
        time.sleep(0.5)  # subscriptions propagate
        typed, raw = _round_trips(bus, n, warmup=200)
        typed_rate, sent_rate = _throughput(bus, flood_s)
    finally:
        peer.stdin.close()
        peer.wait(5)
        bus.close()
    p = {q: (float(np.percentile(typed, q)), float(np.percentile(raw, q))) for q in (50, 99)}
    return {
        "typed_rtt_p50_us": round(p[50][0], 1),
        "typed_rtt_p99_us": round(p[99][0], 1),
        "raw_rtt_p50_us": round(p[50][1], 1),
        "raw_rtt_p99_us": round(p[99][1], 1),
        "ratio_p50": round(p[50][0] / p[50][1], 3),
        "ratio_p99": round(p[99][0] / p[99][1], 3),
        "typed_msgs_per_s": round(typed_rate),
        "sent_msgs_per_s": round(sent_rate),
        "round_trips": n,
        "message": f"ArmState, {len(encode(_sample_msg(0)))} B msgpack",
        "peak_rss_bytes": peak_rss_bytes(),
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--echo-peer", metavar="ENDPOINT", required=True)
    run_echo_peer(ap.parse_args().echo_peer)
