"""`asa bench sim`: simulated seconds per wall-clock second of one participant's whole session (tasks 1–3 ×
3 trials, the rests between them) in batch, with every signal and both cameras (face 10 Hz, RGB-D 15 Hz), on
one core. The slaves follow their masters directly (the arm controller's relay, without the bus), so the
measure is the simulator's own cost."""

from __future__ import annotations

import time

from common.messages import JointCommand
from common.runtime.health import peak_rss_bytes
from sim.session import SessionPlan, SimSession

T0_NS = 1_700_000_000_000_000_000
MAX_SESSION_S = 3_600.0  # a session that has not ended by then is reported as such (`completed` false)


def run_benchmark(simulated_s: float | None = None, physics_hz: float = 100.0) -> dict:
    """Runs the whole session (or only its first `simulated_s` seconds, a quicker sample) and times it."""
    plan = SessionPlan(site="bench", frames="raw", camera_hz=15.0, face_hz=10.0)
    session = SimSession(plan, T0_NS)
    dt_ns = round(1e9 / physics_hz)
    end_ns = T0_NS + round((MAX_SESSION_S if simulated_s is None else simulated_s) * 1e9)
    t = T0_NS
    counts: dict[str, int] = {}
    t0 = time.perf_counter()
    while t < end_ns and not (simulated_s is None and session.done):
        t += dt_ns
        for pair in ("left", "right"):
            m = session.world.masters[pair]
            cmd = JointCommand(t_ns=t, pair=pair, role="slave", q=m.q.tolist(), gripper_m=m.gripper_m)
            session.on_joint_command("slave", cmd)
        for _key, msg in session.step(t):
            counts[type(msg).__name__] = counts.get(type(msg).__name__, 0) + 1
    wall = time.perf_counter() - t0
    simulated = (t - T0_NS) / 1e9
    return {
        "realtime_factor": round(simulated / wall, 2),
        "simulated_s": round(simulated, 2),
        "wall_s": round(wall, 2),
        "trials": session.trials_run,
        "completed": session.done,
        "messages": counts,
        "target_realtime_factor": 60.0,
        "peak_rss_bytes": peak_rss_bytes(),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run_benchmark()))
