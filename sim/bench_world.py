"""Benchmark of the simulation core: world steps with task rules, and overhead RGB-D frames with moving arms.

`run_benchmark(seconds)` drives both slaves along smooth joint paths around a tool-down pose (as teleop
does), steps the world at 100 Hz with Task 1's rules, renders a frame every 1/15 s of sim time, and keeps
going for `seconds` of wall time. A 60× faster-than-real-time study at 15 Hz needs ≤ ~1.1 ms per frame plus
the steps: `sim_speed` is the sim seconds done per wall second, everything included.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

import numpy as np

from sim.camera import FrameClock, RgbdCamera, load_camera_config
from sim.tasks import TaskTrial, load_tasks_config
from sim.world import PAIRS, World, load_world_config

DT_S = 0.01
READY = np.array([0.0, 1.72, -1.04, 0.0, 0.98, 0.0])
SWING = np.array([0.5, 0.25, 0.25, 0.0, 0.2, 0.3])  # rad, amplitude of the teleop-like joint paths


def run_benchmark(seconds: float = 3.0) -> dict:
    """Figures: render_ms_p50/p99 (moving arms), render_idle_ms_p50 (nothing moved), world_step_us
    (world step + task rules, p50), sim_speed, frames, peak_rss_bytes."""
    world = World(load_world_config())
    tasks = load_tasks_config()
    trial = TaskTrial(tasks.task(1), tasks, world, np.random.default_rng(0))
    camera = RgbdCamera(load_camera_config(), world.base_poses())
    clock = FrameClock(camera.config.rate_hz)
    camera.render(world.state(*trial.bodies()))  # the cached table and fixed layer
    render_s, step_s = [], []
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        t = world.t_s
        for k, pair in enumerate(PAIRS):
            phase = 1.3 * t + k
            world.slaves[pair].command(READY + SWING * np.sin(phase * np.array([1.0, 0.7, 0.9, 1.0, 1.1, 0.5])),
                                       0.04 + 0.03 * np.sin(phase))  # fmt: skip
        t0 = time.perf_counter()
        world.step(DT_S)
        trial.update()
        t1 = time.perf_counter()
        step_s.append(t1 - t0)
        if clock.due(world.t_s):
            camera.render(world.state(*trial.bodies()))
            render_s.append(time.perf_counter() - t1)
    wall = time.perf_counter() - start
    state = world.state(*trial.bodies())
    camera.render(state)
    idle = []
    for _ in range(30):
        t0 = time.perf_counter()
        camera.render(state)
        idle.append(time.perf_counter() - t0)
    render_ms = np.array(render_s) * 1e3
    return {
        "render_ms_p50": float(np.percentile(render_ms, 50)),
        "render_ms_p99": float(np.percentile(render_ms, 99)),
        "render_idle_ms_p50": float(np.median(idle) * 1e3),
        "world_step_us": float(np.median(step_s) * 1e6),
        "sim_speed": world.t_s / wall,
        "frames": len(render_s),
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    print(json.dumps(run_benchmark(parser.parse_args().seconds), indent=2))


if __name__ == "__main__":
    main()
