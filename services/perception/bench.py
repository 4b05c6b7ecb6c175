"""Perception and trigger benchmarks: throughput, per-stage time and peak RSS, single thread.

One perception frame = colour detection + depth at every detection + deprojection of every object, on
640×480 synthetic RGB-D frames (`synthetic.task_scene`), the work the perception node does per frame.
"""

from __future__ import annotations

import time

import numpy as np

from common.images import opencv_single_thread
from common.runtime.health import peak_rss_bytes
from services.perception.detectors import ColorDetector
from services.perception.geometry import Intrinsics, deproject_pixels, depth_at
from services.perception.synthetic import render_scene, task_scene

BENCH_INTRINSICS = Intrinsics(
    width=640,
    height=480,
    fx=386.0,
    fy=386.0,
    ppx=320.0,
    ppy=240.0,
    model="inverse_brown_conrady",
    coeffs=(-0.055, 0.066, 0.0009, -0.0006, -0.021),
)
DEPTH_SCALE = 0.001
_N_FRAMES = 8


def _frames(detector: ColorDetector) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(0)
    scene = task_scene(detector.table, BENCH_INTRINSICS)
    return [render_scene(detector.table, scene, noise_sigma=6.0, rng=rng) for _ in range(_N_FRAMES)]


def run_benchmark(seconds: float = 3.0) -> dict:
    """Frames per second and mean ms per stage (`detect_ms`, `depth_ms`, `deproject_ms`) over `seconds`."""
    detector = ColorDetector()
    frames = _frames(detector)
    stage = {"detect": 0.0, "depth": 0.0, "deproject": 0.0}
    n_frames = n_objects = n_localized = 0
    with opencv_single_thread():
        start = time.perf_counter()
        while time.perf_counter() - start < seconds or n_frames == 0:
            rgb, depth = frames[n_frames % len(frames)]
            t0 = time.perf_counter()
            detections = detector.detect(rgb)
            t1 = time.perf_counter()
            z = [depth_at(depth, DEPTH_SCALE, mask=d.mask, box=d.box) for d in detections]
            t2 = time.perf_counter()
            found = [(d.centre, zi) for d, zi in zip(detections, z, strict=True) if zi is not None]
            if found:
                deproject_pixels(np.array([c for c, _ in found]), np.array([zi for _, zi in found]), BENCH_INTRINSICS)
            t3 = time.perf_counter()
            stage["detect"] += t1 - t0
            stage["depth"] += t2 - t1
            stage["deproject"] += t3 - t2
            n_frames += 1
            n_objects += len(detections)
            n_localized += len(found)
        elapsed = time.perf_counter() - start
    return {
        "frames": n_frames,
        "fps": n_frames / elapsed,
        "objects_per_frame": n_objects / n_frames,
        "localized_per_frame": n_localized / n_frames,
        **{f"{k}_ms": v / n_frames * 1000 for k, v in stage.items()},
        "peak_rss_bytes": peak_rss_bytes(),
    }


def run_trigger_benchmark(n: int = 200_000) -> dict:
    """Mean µs per `AdverseTrigger.update` over a stream of n predictions at 10 Hz."""
    from services.coordinator.trigger import AdverseTrigger

    rng = np.random.default_rng(0)
    p = rng.random(n).tolist()
    trigger = AdverseTrigger(theta=0.6, hold_s=1.0, max_gap_s=0.5, cooldown_s=10.0)
    start = time.perf_counter()
    fired = sum(trigger.update(i * 0.1, pi) for i, pi in enumerate(p))
    elapsed = time.perf_counter() - start
    return {"updates": n, "update_us": elapsed / n * 1e6, "triggers": fired, "peak_rss_bytes": peak_rss_bytes()}


if __name__ == "__main__":
    print(run_benchmark())
    print(run_trigger_benchmark())


def run_query_benchmark(n: int = 500) -> dict:
    """The target queryable's round trip over Zenoh: one session answers from a TargetCache, another asks."""
    from common import keys
    from common.bus import open_zenoh
    from common.config import BusConfig
    from common.messages import TargetQuery, TargetReply
    from services.bench.loopback import free_port
    from services.perception.cache import CachedTarget, TargetCache

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = open_zenoh(BusConfig(site="qbench", connect=[], listen=[endpoint]))
    client = open_zenoh(BusConfig(site="qbench", connect=[endpoint]))
    cache = TargetCache({"red_block"}, ("left", "right"))
    now = time.time_ns()
    cache.update(CachedTarget("red_block", now, np.zeros(3), {"left": np.ones(3), "right": np.ones(3)}, 1.0))
    server.queryable(
        keys.target_query("qbench", "*", "*"), TargetQuery,
        lambda _k, q: cache.lookup(q.object_name, q.pair, time.time_ns(), max_age_s=3600.0),
    )  # fmt: skip
    time.sleep(0.5)
    rtt = []
    try:
        for i in range(n + 50):
            q = TargetQuery(t_ns=time.time_ns(), object_name="red_block", pair="left", max_age_s=3600.0)
            t0 = time.perf_counter()
            replies = client.query(keys.target_query("qbench", "red_block", "left"), q, TargetReply, timeout_s=1.0)
            if i >= 50 and replies:
                rtt.append((time.perf_counter() - t0) * 1e3)
    finally:
        client.close()
        server.close()
    arr = np.asarray(rtt)
    return {
        "query_rtt_p50_ms": round(float(np.percentile(arr, 50)), 3),
        "query_rtt_p99_ms": round(float(np.percentile(arr, 99)), 3),
    }


def run_perception_benchmark() -> dict:
    """`asa bench perception`: the frame pipeline and the queryable round trip."""
    return {**run_benchmark(), **run_query_benchmark()}
