"""Assist episodes: planning refusals before any command, handover of one pair, execution, and the way back."""

import numpy as np
import pytest

from common import keys
from common.config import load_config
from common.messages import ArmState, AssistEvent, AssistRequest
from services.arm_controller.config import ArmControllerConfig
from services.arm_controller.controller import ArmControllerCore
from services.arm_controller.drivers import ArmMode
from services.arm_controller.kinematics import ArmKinematics
from services.arm_controller.pair import ArmSpec
from services.arm_controller.planning import ApproachPlanner
from tests.arm_controller.rig import CONFIG, DT, OBJECT, OFFSET, Q_HOME, ArmRig, max_step, q_of

STEP = 0.015


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics.default()


def _assisted(rig: ArmRig, episode: str = "e1") -> AssistEvent:
    rig.request("left", episode)
    return rig.run_until_event(episode, "completed", timeout_s=5.0)


def test_an_assist_moves_one_pair_while_the_other_keeps_relaying(kin):
    rig = ArmRig()
    rig.start_manual()
    right_master = rig.arms[("right", "master")]
    right_master.hand_dq = np.array([0.1, 0.05, -0.05, 0.0, 0.0, 0.1])
    t0 = rig.now_ns
    done = _assisted(rig)
    accepted = rig.run_until_event("e1", "accepted")
    # the left pair: only trajectory commands while the episode runs, slave at the TCP target at the end
    left = rig.sent("left", "slave", after_ns=accepted.t_ns)
    during = [c for c in left if c.t_ns <= done.t_ns]
    assert {c.source for c in during} == {"assist"} and {c.episode_id for c in during} == {"e1"}
    tcp = kin.fk(np.array(during[-1].q))[:3, 3]
    np.testing.assert_allclose(tcp, np.add(OBJECT, OFFSET), atol=1e-4)
    assert kin.fk(np.array(during[-1].q))[2, 2] == pytest.approx(-1.0, abs=1e-4)  # tool points down
    # the master was driven along the same trajectory (identity calibration): the operator's cue
    masters = [c for c in rig.sent("left", "master", "assist") if c.t_ns <= done.t_ns]
    assert len(masters) == len(during)
    np.testing.assert_allclose(q_of(masters), q_of(during), atol=1e-12)
    np.testing.assert_allclose(rig.arms[("left", "master")].q, during[-1].q, atol=0.01)
    # the right pair relayed every cycle, and its slave tracked its master throughout
    right = rig.sent("right", "slave", after_ns=t0)
    assert {c.source for c in right} == {"relay"}
    assert len(right) == pytest.approx((rig.now_ns - t0) / 1e9 / DT, abs=1)
    right_states = [s for s in rig.states if s.pair == "right" and s.t_ns > t0]
    masters_q = {s.t_ns: s.q for s in right_states if s.role == "master"}
    gaps = [
        np.abs(np.subtract(s.q, masters_q[s.t_ns])).max()
        for s in right_states
        if s.role == "slave" and s.t_ns in masters_q
    ]
    assert len(gaps) > 50 and max(gaps) < 0.02


def test_episode_events_go_accepted_running_completed_with_rising_progress():
    rig = ArmRig()
    rig.start_manual()
    _assisted(rig)
    states = [e.state for e in rig.episode("e1")]
    assert states[0] == "accepted" and states[-1] == "completed"
    assert set(states[1:-1]) == {"running"} and len(states) > 5
    progress = [e.progress for e in rig.episode("e1")[1:]]
    assert progress == sorted(progress) and progress[-1] == 1.0 and 0.0 <= progress[0] < 0.05
    assert all(e.source == "arm_controller" and e.object_name == "red_block" for e in rig.episode("e1"))
    modes = [(m.mode, m.episode_id) for m in rig.modes if m.pair == "left"]
    assert ("assist", "e1") in modes


def test_the_master_is_driven_only_during_the_assist():
    rig = ArmRig()
    rig.start_manual()
    master = rig.node.drivers[("left", "master")]
    assert master.commanded_mode is ArmMode.TEACH
    rig.request("left", "e1")
    rig.run_until_event("e1", "running")
    assert master.commanded_mode is ArmMode.MOTION_OUTPUT
    assert rig.node.drivers[("right", "master")].commanded_mode is ArmMode.TEACH
    rig.run_until_event("e1", "completed")
    rig.run(DT)
    assert master.commanded_mode is ArmMode.TEACH


def test_control_returns_to_manual_without_a_jump():
    rig = ArmRig()
    rig.start_manual()
    master = rig.arms[("left", "master")]
    master.hand_dq = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])  # the operator keeps a light hand on it
    t0 = rig.now_ns
    done = _assisted(rig)
    manual = rig.run_until_mode("left", "manual", timeout_s=2.0)
    assert [m.mode for m in rig.modes if m.pair == "left" and m.t_ns >= done.t_ns][:1] == ["aligning"]
    rig.run(0.5)
    sent = rig.sent("left", "slave", after_ns=t0)
    assert max_step(sent) <= STEP + 1e-12  # relay → assist → align → relay: no step above the clamp
    sources = [c.source for c in sent]
    assert sources.index("assist") < sources.index("align") < len(sources) - sources[::-1].index("relay")
    after = [c for c in sent if c.t_ns > manual.t_ns]
    np.testing.assert_allclose(after[-1].q, master.q, atol=0.05 * DT + 1e-9)  # relaying the operator again


def test_a_master_that_cannot_be_driven_leaves_the_slave_waiting_for_the_operator():
    rig = ArmRig(['pairs.left.master={type = "sim", can_drive_master = false}'])
    rig.start_manual()
    _assisted(rig)
    assert rig.sent("left", "master") == []
    rig.run(0.5)
    mode = rig.mode("left")
    assert mode.mode == "aligning" and "move the master to the slave" in mode.reason  # no jump back to the hand
    last = rig.sent("left", "slave")[-1]
    assert last.source == "assist"


@pytest.mark.parametrize(
    ("kwargs", "code", "text"),
    [
        ({"p_object": [0.30, 0.0, 0.25]}, "no_ik", "no top-down IK solution"),
        ({"p_object": [0.70, 0.0, 0.0]}, "workspace", "outside the workspace box"),
        ({"p_object": [0.3, 0.0, -0.058]}, "workspace", "below the table clearance plane"),
        ({"age_s": 0.8}, "stale_target", "is 0.80 s old (limit 0.50 s)"),
        ({"age_s": -1.0}, "invalid_request", "in the future"),
        ({"p_object": [0.3, 0.0]}, "invalid_request", "p_object must be 3 finite coordinates"),
        ({"offset": [0.0, float("nan"), 0.0]}, "invalid_request", "approach_offset"),
        ({"key_pair": "right"}, "invalid_request", "arrived on pair 'right'"),
    ],
)
def test_an_infeasible_or_bad_request_is_refused_before_any_command(kwargs, code, text):
    rig = ArmRig()
    rig.start_manual()
    t0 = rig.now_ns
    rig.request("left", "e9", **kwargs)
    rig.run(0.2)
    events = rig.episode("e9")
    assert [e.state for e in events] == ["refused"]
    assert events[0].reason.startswith(f"{code}: ") and text in events[0].reason
    assert rig.sent("left", "master") == [] and {c.source for c in rig.sent("left", "slave", after_ns=t0)} == {"relay"}
    assert rig.node.drivers[("left", "master")].commanded_mode is ArmMode.TEACH
    assert rig.mode("left").mode == "manual"


def test_a_trajectory_the_master_cannot_follow_is_refused_for_joint_limits():
    lower, upper = "[-0.3, 0.0, -2.967, -1.745, -1.22, -2.094]", "[0.3, 3.14, 0.0, 1.745, 1.22, 2.094]"
    master_limits = f"limits = {{lower_rad = {lower}, upper_rad = {upper}}}"
    rig = ArmRig([f'pairs.left.master={{type = "sim", {master_limits}}}'])
    rig.start_manual()
    rig.request("left", "e2", p_object=[0.20, 0.15, 0.0])  # joint 1 must turn ≈ 0.64 rad
    rig.run(0.1)
    (refused,) = rig.episode("e2")
    assert refused.state == "refused" and refused.reason.startswith("joint_limits: the master's image")
    assert rig.sent("left", "master") == []


def test_requests_for_a_busy_pair_or_while_stopped_are_refused():
    rig = ArmRig()
    rig.start_manual()
    rig.request("left", "e1")
    rig.run(0.1)
    rig.request("left", "e2")
    rig.run(0.05)
    (busy,) = rig.episode("e2")
    assert busy.reason.startswith("pair_busy: pair left is assist")
    rig.run_until_event("e1", "completed")
    rig.request("left", "e3")  # aligning after the episode: still busy
    rig.run(DT)
    assert rig.episode("e3")[0].reason.startswith("pair_busy: pair left is aligning")
    rig.stop(source="pedal", reason="operator pressed the pedal")
    rig.run(0.1)
    rig.request("right", "e4")
    rig.run(0.05)
    (stopped,) = rig.episode("e4")
    assert stopped.reason == "stop_active: operator stop from 'pedal': operator pressed the pedal"
    assert rig.node.health_extra()["episodes_refused"] == 3.0


def test_a_slave_not_reporting_trajectory_mode_is_refused(kin):
    """On the core alone: a real arm can report another mode than it was set to (a teach button pressed)."""
    cfg = load_config(CONFIG, ArmControllerConfig)
    spec = ArmSpec(lower=kin.lower, upper=kin.upper)
    specs = {(p, r): spec for p in ("left", "right") for r in ("master", "slave")}
    planners = {p: ApproachPlanner(kin, cfg.assist.limits) for p in ("left", "right")}
    core = ArmControllerCore(cfg, specs, planners)
    t = 1_000_000_000

    def state(role: str, mode: str) -> ArmState:
        return ArmState(
            t_ns=t, pair="left", role=role, q=Q_HOME.tolist(), dq=[0.0] * 6, gripper_m=0.0, mode=mode, enabled=True
        )

    for _ in range(200):
        t += 5_000_000
        core.tick(t, {("left", "master"): state("master", "teach"), ("left", "slave"): state("slave", "teach")})
    assert core.mode("left").value == "manual"
    req = AssistRequest(
        t_ns=t, episode_id="e5", pair="left", object_name="cup", p_object=OBJECT, target_t_ns=t, approach_offset=OFFSET
    )
    core.on_assist_request("left", req, t)
    (event,) = [o for o in core.take() if isinstance(o, AssistEvent)]
    assert event.state == "refused" and event.reason.startswith("trajectory_mode: slave reports mode 'teach'")


def test_losing_the_coordinator_during_an_episode_stops_it_safely():
    rig = ArmRig()
    rig.start_manual()
    rig.request("left", "e1")
    rig.run(0.4)
    rig.token.close()
    aborted = rig.run_until_event("e1", "aborted", timeout_s=0.1)
    assert aborted.reason.startswith("coordinator_lost: liveliness of 'coordinator' lost")
    stopped = rig.mode("left")
    assert stopped.mode == "stopped"
    rig.run_until_mode("left", "manual", timeout_s=3.0)
    sent = rig.sent("left", "slave", after_ns=aborted.t_ns)
    assert sent[0].source == "stop" and max_step(rig.sent("left", "slave")) <= STEP + 1e-12
    v = np.diff(q_of([c for c in sent if c.source == "stop"]), axis=0) / DT
    assert np.abs(v).max() <= 1.0 + 1e-6  # within v_max while braking
    assert np.abs(v[-1]).max() < 0.05


@pytest.mark.parametrize("kind", ["end", "exit", "stop"])
def test_the_end_of_the_trial_ends_the_episode(kind):
    rig = ArmRig()
    rig.start_manual()
    rig.request("left", "e1")
    rig.run(0.3)
    rig.task_event(kind)
    aborted = rig.run_until_event("e1", "aborted", timeout_s=0.1)
    assert aborted.reason.startswith(f"trial_end: task event '{kind}'")
    rig.run_until_mode("left", "manual", timeout_s=3.0)


def _coordinator_ends(state: str, reason: str) -> tuple[ArmRig, AssistEvent]:
    """A running episode e1 on the left pair that the coordinator then ends as `state`; the arm's last event."""
    rig = ArmRig()
    rig.start_manual()
    rig.request("left", "e1")
    rig.run(0.3)
    ev = AssistEvent(t_ns=rig.now_ns, episode_id="e1", pair="left", state=state, reason=reason, source="coordinator")
    rig.probe.publish(keys.assist_episode("sim", "left"), ev)
    return rig, rig.run_until_event("e1", "aborted", timeout_s=0.1)


def test_the_coordinator_can_abort_its_episode():
    _, aborted = _coordinator_ends("aborted", "ran too long")
    assert aborted.reason == "coordinator_abort: ran too long"


def test_an_episode_the_coordinator_completes_ends_the_trajectory_and_the_pair_returns_to_manual():
    rig, ended = _coordinator_ends("completed", "sub-goal 'pick' achieved")
    assert ended.reason == "coordinator_completed: sub-goal 'pick' achieved"
    rig.run_until_mode("left", "manual", timeout_s=3.0)
    rig.request("left", "e2")  # the pair is free again, as the coordinator told the operator
    assert rig.run_until_event("e2", "accepted", timeout_s=0.1).state == "accepted"


def test_a_slave_that_stops_tracking_aborts_the_episode_as_an_execution_error():
    rig = ArmRig()
    rig.start_manual()
    rig.arms[("left", "slave")].v_max = 0.01  # a jammed arm: it cannot keep up
    rig.request("left", "e1", p_object=[0.20, 0.15, 0.0])
    aborted = rig.run_until_event("e1", "aborted", timeout_s=3.0)
    assert aborted.reason.startswith("execution_error: slave tracking error") and "above 0.200 rad" in aborted.reason


def test_a_vibrate_cue_shakes_the_driven_master_briefly():
    rig = ArmRig()
    rig.start_manual()
    rig.display_cue("left")  # the display cue arrives as the episode is announced
    rig.run(0.02)
    rig.request("left", "e1")
    rig.run_until_event("e1", "completed", timeout_s=5.0)
    slaves = rig.sent("left", "slave", "assist")
    masters = rig.sent("left", "master", "assist")
    shake = q_of(masters) - q_of(slaves)
    assert np.abs(shake[:, :5]).max() < 1e-12  # only the wrist roll (j6) oscillates
    assert 0.015 < np.abs(shake[:, 5]).max() <= 0.02 + 1e-9
    assert abs(shake[0, 5]) < 1e-3 and abs(shake[-1, 5]) < 1e-12  # it starts and ends smoothly
    assert rig.node.health_extra()["cues_rendered"] == 1.0
