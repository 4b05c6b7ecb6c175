"""`asa bench sim`: simulated seconds per wall-clock second of one participant's whole session (tasks 1–3 ×
3 trials, the rests between them) in batch, with every signal and both cameras (face 10 Hz, RGB-D 15 Hz), on
one core (OpenCV single-threaded). The slaves follow their masters directly (the arm controller's relay,
without the bus), so the measure is the simulator's own cost.

It also times the two cameras alone, mid-trial: one RGB-D frame (render and raw payload) and one face frame
(render and JPEG) at the session's sizes. Their cost per simulated second at the benchmark's rates is a floor
under the whole session's, so `camera_bound_realtime_factor` is the most any speed-up of the rest could reach.
And it runs the same session again with no output at all (no cameras, signals or arm states): the world, the
operator and the task rules stepping at the physics rate. The streams do not act back on the session here, so
it is the same session; its cost (`world_ms_per_simulated_s`) is the other floor, `world_bound_realtime_factor`
what the simulator would reach if every stream were free."""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np

from common.images import encode_face_frame, encode_rgbd, opencv_single_thread
from common.messages import JointCommand
from common.runtime.health import peak_rss_bytes
from sim.face_render import render_face
from sim.session import SessionPlan, SimSession

T0_NS = 1_700_000_000_000_000_000
MAX_SESSION_S = 3_600.0  # a session that has not ended by then is reported as such (`completed` false)
CAMERA_SAMPLE_S = 20.0  # the cameras are timed this far into the session (the first trial, arms moving)
CAMERA_FRAMES = 60


def run_benchmark(simulated_s: float | None = None, physics_hz: float = 100.0) -> dict:
    """Runs the whole session (or only its first `simulated_s` seconds, a quicker sample) and times it, on one
    thread: OpenCV's pool would put part of the face camera's work, and its spinning, on a second core."""
    with opencv_single_thread():
        return _measure(simulated_s, physics_hz)


def _measure(simulated_s: float | None, physics_hz: float) -> dict:
    plan = SessionPlan(site="bench", frames="raw", camera_hz=15.0, face_hz=10.0)
    session = SimSession(plan, T0_NS)
    dt_ns = round(1e9 / physics_hz)
    end_ns = T0_NS + round((MAX_SESSION_S if simulated_s is None else simulated_s) * 1e9)
    counts: dict[str, int] = {}
    t0 = time.perf_counter()
    t = _run(session, T0_NS, end_ns, dt_ns, until_done=simulated_s is None, counts=counts)
    wall = time.perf_counter() - t0
    simulated = (t - T0_NS) / 1e9
    rgbd_ms, face_ms = _camera_costs_ms(plan, dt_ns)
    camera_ms = plan.camera_hz * rgbd_ms + plan.face_hz * face_ms  # per simulated second
    quiet = dataclasses.replace(plan, camera_hz=0.0, face_hz=0.0, signal_hz=0.0, arm_state_hz=0.0)
    start = time.perf_counter()
    t_quiet = _run(SimSession(quiet, T0_NS), T0_NS, t, dt_ns, until_done=simulated_s is None, counts={})
    world_ms = (time.perf_counter() - start) * 1e3 / max((t_quiet - T0_NS) / 1e9, 1e-9)
    return {
        "realtime_factor": round(simulated / wall, 2),
        "simulated_s": round(simulated, 2),
        "wall_s": round(wall, 2),
        "trials": session.trials_run,
        "completed": session.done,
        "messages": counts,
        "target_realtime_factor": 60.0,
        "rgbd_frame_ms": round(rgbd_ms, 3),
        "face_frame_ms": round(face_ms, 3),
        "camera_ms_per_simulated_s": round(camera_ms, 2),
        "camera_bound_realtime_factor": round(1e3 / camera_ms, 1),
        "world_simulated_s": round((t_quiet - T0_NS) / 1e9, 2),
        "world_ms_per_simulated_s": round(world_ms, 2),
        "world_bound_realtime_factor": round(1e3 / world_ms, 1),
        "ms_per_simulated_s": round(wall * 1e3 / simulated, 2),
        "streams_ms_per_simulated_s": round(wall * 1e3 / simulated - world_ms, 2),
        "opencv_threads": cv2.getNumThreads(),
        "peak_rss_bytes": peak_rss_bytes(),
    }


def _run(session: SimSession, t: int, end_ns: int, dt_ns: int, *, until_done: bool, counts: dict[str, int]) -> int:
    """Steps `session` from `t` to `end_ns` (or its end) with the slaves following their masters; the last t."""
    while t < end_ns and not (until_done and session.done):
        t += dt_ns
        for pair in ("left", "right"):
            m = session.world.masters[pair]
            cmd = JointCommand(t_ns=t, pair=pair, role="slave", q=m.q.tolist(), gripper_m=m.gripper_m)
            session.on_joint_command("slave", cmd)
        for _key, msg in session.step(t):
            counts[type(msg).__name__] = counts.get(type(msg).__name__, 0) + 1
    return t


def _camera_costs_ms(plan: SessionPlan, dt_ns: int) -> tuple[float, float]:
    """Milliseconds per RGB-D frame and per face frame, timed in a fresh session of `plan` from CAMERA_SAMPLE_S
    in: the session steps on between frames (untimed), so the arms move from one frame to the next as they do."""
    session = SimSession(plan, T0_NS)
    t = _run(session, T0_NS, T0_NS + round(CAMERA_SAMPLE_S * 1e9), dt_ns, until_done=False, counts={})
    cam, rgbd_s, face_s = session.camera, 0.0, 0.0
    for k in range(CAMERA_FRAMES):
        t = _run(session, t, t + round(1e9 / plan.camera_hz), dt_ns, until_done=False, counts={})
        bodies = session.trial.bodies() if session.trial is not None else ((), ())
        params = session.face.step(1.0 / plan.face_hz, session.state)
        start = time.perf_counter()
        color, depth = cam.render(session.world.state(*bodies), copy=False)
        encode_rgbd(t, "bench", color, depth, cam.depth_scale, cam.intrinsics, color_format="rgb8", depth_raw=True)
        rgbd_s += time.perf_counter() - start
        start = time.perf_counter()
        img = render_face(params, plan.face_size, rng=np.random.default_rng([plan.seed, k]), gray=True)
        encode_face_frame(t, "bench", img, k)
        face_s += time.perf_counter() - start
    return rgbd_s * 1e3 / CAMERA_FRAMES, face_s * 1e3 / CAMERA_FRAMES
