"""`asa bench recorder`: the recorder's CPU and memory under a live stream mix, against a bare Zenoh subscriber.

The recorder runs live (`python -m services.recorder`, its deployed config) in a subprocess that connects to
this process's Zenoh session and records into a temporary directory. This process publishes the busiest
streams of the simulator profile, with their real types, rates and payloads: the four arms' `ArmState` at
100 Hz, the two slaves' `JointCommand` at 200 Hz, `AffectEstimate` at 10 Hz, a face `FaceFrame` (JPEG,
320×240 grey) at 10 Hz and an overhead `RgbdFrame` (JPEG colour + PNG16 depth of the simulator's 640×480
render) at 15 Hz: ~835 messages a second.

The baseline is the same run with a subprocess that only subscribes to everything through zenoh-python with a
callback that does nothing: what receiving those samples costs a process before any of the recorder's work.
Figures: `cpu_percent` of the recorder (DESIGN.md §7 budget: 20 % of a core), `baseline_cpu_percent`, their
`ratio`, `messages_per_s` published, `recorded` against `published` (read back from the MCAP files: nothing
may be lost), `bytes_per_s` written and the recorder's `peak_rss_bytes`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from common import keys
from common.bus import open_zenoh
from common.config import BusConfig
from common.images import encode_face_frame, encode_rgbd
from common.labels import AFFECT_STATES, PAIRS
from common.messages import AffectEstimate, ArmState, JointCommand, Message, ModalityAvailability
from common.runtime.health import cpu_seconds
from common.time import wall_ns
from services.bench.loopback import free_port, stop_child, wait_alive
from services.recorder.reader import read_recording

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "deploy" / "config" / "recorder.toml"
SITE = "bench"
TARGETS = {"cpu_percent": ("<=", 20.0), "peak_rss_bytes": ("<=", 250e6)}
SETTLE_S = 1.0  # after the recorder's token appears: its subscription reaches this session

# the bare subscriber of the baseline: zenoh-python, everything under the site, a callback that does nothing
_BASELINE = """
import json, sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"peer"')
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
c.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(c) as s:
    token = s.liveliness().declare_token(sys.argv[3])
    sub = s.declare_subscriber(sys.argv[2] + "/**", lambda sample: None)
    while True:
        time.sleep(1.0)
"""


def _frames() -> tuple[Message, Message]:
    """One overhead RGB-D frame and one face frame, encoded as the simulator's live profile does."""
    from sim.camera import RgbdCamera, load_camera_config
    from sim.tasks import TaskTrial, load_tasks_config
    from sim.world import World, load_world_config

    world = World(load_world_config())
    tasks = load_tasks_config()
    trial = TaskTrial(tasks.task(1), tasks, world, np.random.default_rng(0))  # the table with task 1's objects
    camera = RgbdCamera(load_camera_config(), world.base_poses())
    color, depth = camera.render(world.state(*trial.bodies()))
    rgbd = encode_rgbd(0, "overhead", color, depth, camera.depth_scale, camera.intrinsics)
    face = np.ascontiguousarray(color[::2, ::2].mean(axis=2).astype(np.uint8)[:240, :320])
    return rgbd, encode_face_frame(0, "face", face)


def _mix() -> list[tuple[str, float, Callable[[int], Message]]]:
    """(key, rate Hz, message at t_ns) of every stream the benchmark publishes."""
    rgbd, face = _frames()
    q = [0.0, 1.72, -1.04, 0.0, 0.98, 0.0]
    p = [1.0 / len(AFFECT_STATES)] * len(AFFECT_STATES)
    every = ModalityAvailability(face=True, physio=True, motion_left=True, motion_right=True)
    mix: list[tuple[str, float, Callable[[int], Message]]] = []
    for pair in PAIRS:
        for role in ("master", "slave"):

            def state(t: int, pair: str = pair, role: str = role) -> Message:
                return ArmState(t_ns=t, pair=pair, role=role, q=q, dq=[0.0] * 6, gripper_m=0.04, mode="", enabled=True)

            mix.append((keys.arm_state(SITE, pair, role), 100.0, state))

        def command(t: int, pair: str = pair) -> Message:
            return JointCommand(t_ns=t, pair=pair, role="slave", q=q, gripper_m=0.04)

        mix.append((keys.joint_command(SITE, pair, "slave"), 200.0, command))
    mix.append((keys.affect(SITE, "bench"), 10.0, lambda t: AffectEstimate(
        t_ns=t, operator="bench", p_states=p, r_categories=[0.4, 0.4, 0.2], p_adverse=0.2, state="neutral",
        category="neutral", availability=every, available=True, model_id="bench")))  # fmt: skip
    mix.append((keys.face_frame(SITE), 10.0, lambda t: _restamp(face, t)))
    mix.append((keys.rgbd(SITE, "overhead"), 15.0, lambda t: _restamp(rgbd, t)))
    return mix


def _restamp(msg: Message, t_ns: int) -> Message:
    import msgspec

    return msgspec.structs.replace(msg, t_ns=t_ns)


def _publish(bus, mix, seconds: float) -> int:
    """Publishes every stream of `mix` at its rate for `seconds` (a 1 ms tick); returns how many were sent."""
    pubs = [(bus.publisher(key, type(make(0))), 1.0 / hz, make) for key, hz, make in mix]
    due = [0.0] * len(pubs)
    start, sent = time.monotonic(), 0
    while (now := time.monotonic() - start) < seconds:
        for i, (pub, period, make) in enumerate(pubs):
            while due[i] <= now:
                pub.put(make(wall_ns()))
                due[i] += period
                sent += 1
        time.sleep(0.001)
    return sent


def _spawn(argv: list[str], log) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(argv, cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)


def _measure(argv_for: Callable[[str], list[str]], token: str, mix, seconds: float) -> tuple[float, int, int]:
    """(CPU %, messages published, peak RSS bytes) of the process `argv_for(endpoint)` while `mix` is published."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = open_zenoh(BusConfig(site=SITE, connect=[], listen=[endpoint]))
    with tempfile.TemporaryFile() as log:
        proc = _spawn(argv_for(endpoint), log)
        try:
            if not wait_alive(bus, token, 30.0):
                log.seek(0)
                raise RuntimeError(
                    f"{token} did not appear within 30 s:\n{log.read()[-3000:].decode(errors='replace')}"
                )
            time.sleep(SETTLE_S)
            cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
            sent = _publish(bus, mix, seconds)
            used, wall = cpu_seconds(proc.pid) - cpu0, time.monotonic() - t0
            time.sleep(0.5)  # the last samples arrive and the recorder flushes (flush_s ≤ 0.5 s)
        finally:
            rss = stop_child(proc)
            bus.close()
    return 100.0 * used / wall, sent, rss


def run_benchmark(seconds: float = 20.0) -> dict:
    mix = _mix()
    with tempfile.TemporaryDirectory() as out:

        def recorder(endpoint: str) -> list[str]:
            sets = [f"bus.site={SITE!r}", f'bus.connect=["{endpoint}"]', 'bus.listen=["tcp/127.0.0.1:0"]',
                    f"directory={out!r}", "name='bench'"]  # fmt: skip
            argv = [sys.executable, "-m", "services.recorder", "--config", str(CONFIG)]
            for s in sets:
                argv += ["--set", s]
            return argv

        cpu, sent, rss = _measure(recorder, keys.liveliness(SITE, "recorder"), mix, seconds)
        files = sorted(Path(out).glob("bench-*.mcap"))
        ours = {key for key, _, _ in mix}
        recorded = sum(1 for m in read_recording(files) if m.key in ours)
        written = sum(f.stat().st_size for f in files)

    def baseline(endpoint: str) -> list[str]:
        return [sys.executable, "-c", _BASELINE, endpoint, keys.root(SITE), keys.liveliness(SITE, "baseline")]

    base_cpu, _, _ = _measure(baseline, keys.liveliness(SITE, "baseline"), mix, seconds)
    return {
        "cpu_percent": round(cpu, 2),
        "baseline_cpu_percent": round(base_cpu, 2),
        "ratio": round(cpu / max(base_cpu, 1e-9), 2),
        "messages_per_s": round(sent / seconds, 1),
        "published": sent,
        "recorded": recorded,
        "bytes_per_s": round(written / seconds),
        "peak_rss_bytes": rss,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run_benchmark(), indent=2))
