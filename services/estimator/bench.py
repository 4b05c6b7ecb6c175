"""`asa bench estimator`: fusion latency (ONNX Runtime, batch 1, one core), the face pipeline's frame rate, and
live sample-arrival → estimate-published latency over Zenoh with the estimator running as its own process.

The end-to-end figure: the benchmark publishes one forearm's PPG at 55 Hz in batches of two samples, so the batch
that completes a 100 ms period is the one that triggers the estimate; each estimate names its newest source
sample (`source_t_ns`); latency = the estimate's arrival here − that batch's publish time."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np

from common import keys
from common.bus import Bus, open_zenoh
from common.config import BusConfig
from common.messages import AffectEstimate, PpgBatch
from common.runtime.health import peak_rss_bytes
from services.bench.loopback import free_port

SITE = "estbench"


def _wait_alive(bus: Bus, name: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if keys.liveliness(SITE, name) in bus.alive(keys.liveliness(SITE, "*"), timeout_s=0.5):
            return
        time.sleep(0.2)
    raise RuntimeError(f"{name} did not come up within {timeout_s} s")


def end_to_end(seconds: float = 10.0) -> dict:
    from sim.signals.ppg import PpgSynth

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--set", f"bus.site={SITE!r}", "--set", "runtime.log_level='warning'"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "services.cli", "router", *common, "--set", f'bus.listen=["{endpoint}"]']
        ),
    ]
    time.sleep(1.0)
    procs.append(
        subprocess.Popen(
            [sys.executable, "-m", "services.cli", "estimator", *common, "--set", f'bus.connect=["{endpoint}"]']
        )
    )
    bus = open_zenoh(BusConfig(site=SITE, connect=[endpoint]))
    published: dict[int, float] = {}
    latencies: list[float] = []
    lock = threading.Lock()

    def on_estimate(_k: str, e: AffectEstimate) -> None:
        now = time.perf_counter()
        with lock:
            sent = published.get(e.source_t_ns)
        if sent is not None:
            latencies.append((now - sent) * 1e3)

    try:
        _wait_alive(bus, "estimator")
        bus.subscribe(keys.affect(SITE, "*"), AffectEstimate, on_estimate, capacity=64)
        rng = np.random.default_rng(0)
        t0 = time.time_ns()
        ppg = {s: PpgSynth(55, rng, t0_ns=t0) for s in ("left",)}
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            now_ns = time.time_ns()
            for side in ppg:
                t, c = ppg[side].step(now_ns, 70.0)
                if len(t):
                    msg = PpgBatch(
                        t_ns=int(t[-1]),
                        side=side,
                        device_id=side,
                        rate_hz=55.0,
                        sample_t_ns=t.tolist(),
                        samples=c.tolist(),
                    )
                    with lock:
                        published[msg.t_ns] = time.perf_counter()
                    bus.publish(keys.ppg(SITE, side), msg)
            time.sleep(2 / 55)
    finally:
        bus.close()
        for p in reversed(procs):
            p.terminate()
            p.wait(10)
    lat = np.asarray(latencies[20:] or latencies or [np.nan])
    return {
        "e2e_p50_ms": round(float(np.percentile(lat, 50)), 2),
        "e2e_p99_ms": round(float(np.percentile(lat, 99)), 2),
        "e2e_samples": len(lat),
    }


def run_benchmark() -> dict:
    from services.estimator.face.bench import run_benchmark as face_benchmark
    from services.estimator.fusion.bench import run_benchmark as fusion_benchmark

    fusion = fusion_benchmark(n=3000)
    face = face_benchmark(seconds=2.0)
    e2e = end_to_end()
    return {
        "fusion_p50_ms": fusion["fusion_p50_ms"],
        "fusion_p99_ms": fusion["fusion_p99_ms"],
        "face_fps": round(face["face_fps"], 1),
        **e2e,
        "peak_rss_bytes": peak_rss_bytes(),
    }
