"""End to end on the in-process bus: the simulator and every service's real code under virtual time.

Marked e2e (`deploy/test.sh -m e2e`): each runs a minute or more of simulated session.
"""

from __future__ import annotations

import pytest

from common import keys
from common.bus import InProcNetwork
from common.messages import AffectEstimate, AssistEvent, JointCommand
from sim.stack import start_stack

pytestmark = pytest.mark.e2e

ADVERSE_SPELL = ["scripted_states=[{from_s = 8.0, to_s = 40.0, state = 'stressed'}]"]
BATCH = ["frames='raw'", "camera_hz=4.0", "face_hz=5.0", "tasks=[1]", "trials_per_task=1", "repeat=false"]


def _run(group: str, seconds: float, sim_extra: list[str] = ()) -> dict:
    net = InProcNetwork("e2e")
    stack = start_stack(net, overrides={"sim": [f"group={group!r}", *BATCH, *sim_extra]})
    seen: dict = {"episodes": {}, "estimates": [], "assist_commands": 0}
    probe = net.session()
    probe.subscribe(keys.assist_episode("e2e", "*"), AssistEvent,
                    lambda k, m: seen["episodes"].setdefault(m.episode_id, []).append(m.state))  # fmt: skip
    probe.subscribe(keys.affect("e2e", "*"), AffectEstimate, lambda k, m: seen["estimates"].append(m))

    def on_command(_k: str, m: JointCommand) -> None:
        seen["assist_commands"] += m.source == "assist"

    probe.subscribe(keys.joint_command("e2e", "*", "*"), JointCommand, on_command)
    seen["t0_ns"] = net.clock.now_ns()
    net.run_for(seconds)
    seen["stack"] = stack
    return seen


def test_group_c_completes_an_assist_episode_in_a_scripted_adverse_session_and_group_a_never_assists():
    c = _run("C", 60.0, ADVERSE_SPELL)
    completed = [e for e, states in c["episodes"].items() if "completed" in states]
    assert completed, f"no completed episode in group C: {c['episodes']}"
    assert c["assist_commands"] > 0
    a = _run("A", 60.0, ADVERSE_SPELL)
    assert a["episodes"] == {} and a["assist_commands"] == 0


def test_a_ble_disconnect_masks_that_side_and_estimates_keep_flowing():
    fault = ["faults=[{from_s = 20.0, to_s = 30.0, device = 'polar-left', fault = 'disconnect'}]"]
    run = _run("A", 32.0, fault)
    t0 = run["t0_ns"]
    during = [e for e in run["estimates"] if t0 + 25e9 <= e.t_ns <= t0 + 29.5e9]
    assert len(during) > 40 and all(e.available for e in during)  # estimates keep flowing at 10 Hz
    assert not during[-1].availability.motion_left and during[-1].availability.motion_right
    assert "motion_left" in during[-1].availability.reasons


def test_a_recorded_session_replays_through_the_estimator_and_reproduces_its_estimates(tmp_path):
    from services.estimator.eval import rerun_estimates
    from services.recorder.reader import read_recording

    net = InProcNetwork("e2e")
    recorder = [f"directory={str(tmp_path)!r}", "name='s'"]
    stack = start_stack(net, overrides={"sim": ["group='A'", *BATCH], "recorder": recorder}, with_recorder=True)
    net.run_for(25.0)
    stack.close()
    (path,) = sorted(tmp_path.glob("s-*.mcap"))
    recorded = {r.message.t_ns: r.message for r in read_recording(path) if isinstance(r.message, AffectEstimate)}
    rerun = {e.t_ns: e for e in rerun_estimates([path], None, "p01")}
    common = sorted(set(recorded) & set(rerun))
    assert len(common) > 0.9 * len(recorded) > 200
    worst = max(max(abs(a - b) for a, b in zip(recorded[t].p_states, rerun[t].p_states, strict=True)) for t in common)
    assert worst < 1e-5, f"the rerun differs from the session by up to {worst:.2e}"
