"""Episode lifecycle on the in-process bus: the real Coordinator against scripted perception and arm controller."""

import pytest

from common import keys
from common.config import load_config
from common.messages import AssistEvent, Health
from services.coordinator.config import CoordinatorConfig
from tests.coordinator.peers import OBJECT_XYZ, PARTICIPANT, CoordinatorRig

RUNNING = ["triggered", "requested", "accepted", "running"]


@pytest.fixture
def rig() -> CoordinatorRig:
    r = CoordinatorRig()
    r.start_trial("red_block", "left")
    return r


def running_episode(rig: CoordinatorRig) -> str:
    rig.adverse()
    rig.run(0.2)
    assert rig.states() == RUNNING
    return rig.events[-1].episode_id


def test_sustained_adverse_runs_an_episode_through_every_transition_to_completion(rig):
    rig.arm.script = [("accepted", "", 0.0), ("running", "", 0.1), ("completed", "approach reached", 0.5)]
    rig.adverse()
    rig.run(1.0)
    assert rig.states() == [*RUNNING, "completed"]
    done = rig.last("completed")
    assert done.reason == "approach reached" and done.pair == "left" and done.object_name == "red_block"
    assert done.policy == "affect" and done.p_adverse == pytest.approx(0.9)
    assert {e.trigger_t_ns for e in rig.events} == {rig.events[0].trigger_t_ns}
    assert rig.events[0].trigger_t_ns > 0
    assert all(e.source == "coordinator" for e in rig.events)


def test_assist_request_carries_fresh_target_offset_of_the_object_class_and_medium_level(rig):
    rig.subgoal("pink_cup", "right", name="place in cup")
    rig.adverse()
    [req] = rig.requests
    assert req.episode_id == f"{PARTICIPANT}-t1r1-e1"
    assert (req.pair, req.object_name, req.level, req.policy) == ("right", "pink_cup", "medium", "affect")
    assert req.p_object == OBJECT_XYZ
    assert req.approach_offset == [0.0, 0.0, 0.05]  # pink_cup's own offset, not task 1's [0, 0, 0.02]
    assert req.target_t_ns == rig.perception.queries[-1].t_ns - round(rig.perception.age_s * 1e9)
    [query] = rig.perception.queries
    assert (query.object_name, query.pair, query.max_age_s) == ("pink_cup", "right", 0.5)


@pytest.mark.parametrize(("top_z", "dz"), [(0.105, -0.03), (0.016, 0.004)])
def test_tube_approach_goes_round_an_upright_tube_and_stops_above_a_lying_one(top_z, dz):
    rig = CoordinatorRig()
    rig.task_id = 2
    rig.start_trial("test_tube_2", "left")
    rig.perception.position = [0.26, 0.1, top_z]
    rig.adverse()
    [req] = rig.requests
    assert req.approach_offset == pytest.approx([0.0, 0.0, dz])  # the TCP at top − 3 cm, and never below 2 cm
    assert req.p_object[2] + req.approach_offset[2] >= 0.02 - 1e-12


def test_operator_display_is_told_with_a_vibration_when_the_pair_is_taken_and_given_back(rig):
    rig.arm.script = [("accepted", "", 0.0), ("completed", "", 0.3)]
    rig.adverse()
    rig.run(0.5)
    start, end = rig.displays
    assert start.cue == end.cue == "vibrate"
    assert start.pair == end.pair == "left" and start.episode_id == end.episode_id == rig.events[-1].episode_id
    assert "left arm" in start.text and "red_block" in start.text and "adverse" in start.text
    assert "ended" in end.text and "You have control" in end.text


def test_episode_ids_are_unique_and_count_per_trial(rig):
    rig.arm.script = [("accepted", "", 0.0), ("completed", "", 0.1)]
    rig.adverse()
    rig.run(10.0)  # past the cooldown
    rig.adverse()
    assert rig.episode_ids() == [f"{PARTICIPANT}-t1r1-e1", f"{PARTICIPANT}-t1r1-e2"]


def test_declining_p_adverse_does_not_end_the_episode(rig):
    running_episode(rig)
    rig.estimates([0.1] * 30)
    assert rig.states() == RUNNING


@pytest.mark.parametrize(
    ("event", "fields", "state", "reason"),
    [
        (
            "progress",
            {"subgoal": "pick red_block", "object_name": "red_block", "pair": "left", "success": True},
            "completed",
            "sub-goal 'pick red_block' achieved",
        ),
        (
            "subgoal",
            {"subgoal": "place in cup", "object_name": "pink_cup", "pair": "left"},
            "completed",
            "sub-goal 'pick red_block' achieved",
        ),
        ("end", {"success": True}, "completed", "task completed"),
        (
            "end",
            {"success": False, "detail": "time limit"},
            "aborted",
            "trial ended without completing the task (time limit)",
        ),
        ("error", {"pair": "left", "detail": "drop"}, "aborted", "execution error: drop"),
        ("stop", {"detail": "experimenter"}, "aborted", "trial stopped (experimenter)"),
        ("exit", {}, "aborted", "operator exited the task"),
    ],
)
def test_task_events_end_the_running_episode(rig, event, fields, state, reason):
    running_episode(rig)
    rig.task(event, **fields)
    assert rig.states() == [*RUNNING, state]
    assert rig.events[-1].reason == reason
    assert rig.displays[-1].cue == "vibrate" and reason in rig.displays[-1].text


def test_error_on_the_other_pair_leaves_the_episode_running(rig):
    running_episode(rig)
    rig.task("error", pair="right", detail="misgrasp")
    assert rig.states() == RUNNING


def test_operator_stop_aborts_the_episode_and_blocks_new_ones_until_released(rig):
    running_episode(rig)
    rig.stop(source="operator pedal", reason="pressed")
    assert rig.states() == [*RUNNING, "aborted"]
    assert rig.events[-1].reason == "stop from operator pedal: pressed"
    rig.run(10.0)
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == "a stop is active (operator pedal: pressed)"
    assert len(rig.requests) == 1
    rig.stop(active=False, source="operator pedal")
    rig.run(10.0)
    rig.adverse()
    assert rig.states()[:2] == ["triggered", "requested"]


def test_arm_controller_execution_error_aborts_the_episode(rig):
    running_episode(rig)
    rig.arm.report("aborted", "joint 3 velocity limit")
    rig.run(0.0)
    assert rig.states() == [*RUNNING, "aborted"]
    assert rig.events[-1].reason == "execution error: joint 3 velocity limit"


@pytest.mark.parametrize("service", ["perception", "arm_controller"])
def test_liveliness_loss_during_an_episode_aborts_it(rig, service):
    running_episode(rig)
    (rig.perception if service == "perception" else rig.arm).die()
    rig.run(0.0)
    assert rig.states() == [*RUNNING, "aborted"]
    assert rig.events[-1].reason == f"{service} lost liveliness during the episode"


def test_no_answer_from_the_arm_controller_aborts_after_the_answer_timeout(rig):
    rig.arm.script = []
    rig.adverse()
    rig.run(0.9)
    assert rig.states() == ["triggered", "requested"]
    rig.run(0.2)
    assert rig.states() == ["triggered", "requested", "aborted"]
    assert rig.events[-1].reason == "arm controller did not answer within 1 s"
    assert rig.displays == []  # the operator never lost control


def test_episode_running_longer_than_the_max_duration_is_aborted(rig):
    running_episode(rig)
    rig.run(19.0)
    assert rig.states() == RUNNING
    rig.run(1.5)
    assert rig.states() == [*RUNNING, "aborted"]
    assert rig.events[-1].reason.startswith("assist ran 20.")
    assert rig.events[-1].reason.endswith("longer than the limit of 20 s")


def test_new_trial_start_aborts_the_episode_of_the_previous_trial(rig):
    running_episode(rig)
    rig.trial = 2
    rig.task("start")
    assert rig.states() == [*RUNNING, "aborted"]
    assert rig.events[-1].reason == f"trial {PARTICIPANT}-t1r1 ended: {PARTICIPANT}-t1r2 started"


def test_events_of_another_trial_are_ignored(rig):
    running_episode(rig)
    rig.trial = 7
    rig.task("end", success=True)
    assert rig.states() == RUNNING
    assert rig.core.health()["ignored_task_events"] == 1.0


def test_stale_target_is_refused_with_its_age(rig):
    rig.perception.age_s = 0.82
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert "target 'red_block' is 0.82 s old (limit 0.5 s)" in rig.events[-1].reason
    assert rig.requests == []


def test_perception_refusal_reason_is_passed_on(rig):
    rig.perception.refuse = "red_block not detected in the last 2.0 s"
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == (
        "perception refused target 'red_block' in the left frame: red_block not detected in the last 2.0 s"
    )


def test_target_older_than_the_limit_is_refused_even_when_perception_answers_ok(rig):
    rig.perception.checks_age = False
    rig.perception.age_s = 0.7
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == "target 'red_block' is 0.70 s old (limit 0.5 s)"


def test_silent_perception_refuses_the_episode(rig):
    rig.perception.silent = True
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == "perception did not answer for target 'red_block' in the left frame within 0.2 s"


def test_arm_controller_refusal_is_a_refused_episode_with_its_reason(rig):
    rig.arm.script = [("refused", "no IK solution for TCP target [0.250, 0.050, 0.120]", 0.0)]
    rig.adverse()
    assert rig.states() == ["triggered", "requested", "refused"]
    assert rig.events[-1].reason == "arm controller refused: no IK solution for TCP target [0.250, 0.050, 0.120]"
    assert rig.displays == []


@pytest.mark.parametrize("service", ["perception", "arm_controller"])
def test_no_episode_opens_while_a_needed_service_is_not_alive(rig, service):
    (rig.perception if service == "perception" else rig.arm).die()
    rig.run(0.0)
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == f"{service} is not alive"
    assert rig.perception.queries == [] and rig.requests == []


def test_service_coming_back_alive_allows_episodes_again(rig):
    rig.perception.die()
    rig.run(0.0)
    rig.adverse()
    assert rig.states()[-1] == "refused"
    rig.perception.come_alive()
    rig.run(10.0)
    rig.adverse()
    assert rig.states()[:2] == ["triggered", "requested"]


def test_trigger_without_a_pending_subgoal_is_refused():
    rig = CoordinatorRig()
    rig.task("start")
    rig.adverse()
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == "no pending sub-goal to assist with"
    assert rig.events[-1].pair == ""


def test_task_without_configured_offset_is_refused():
    rig = CoordinatorRig()
    rig.task_id = 9
    rig.start_trial()
    rig.adverse()
    assert rig.events[-1].reason == "task 9 has no approach offset in the coordinator configuration"


def test_one_episode_per_pair_and_the_other_pair_may_run_meanwhile():
    cfg = load_config("deploy/config/coordinator.toml", CoordinatorConfig, ["affect.cooldown_s=2.0"])
    rig = CoordinatorRig(cfg)
    rig.start_trial("red_block", "left")
    rig.adverse()
    first = rig.events[-1].episode_id
    rig.run(2.0)
    rig.adverse()  # left is still running: refused, not a second left episode
    assert rig.states() == ["triggered", "refused"]
    assert rig.events[-1].reason == f"pair 'left' already has episode {first} (running); one episode per pair"
    rig.subgoal("green_block", "right")  # the task moved on: left's sub-goal is done, right's is pending
    assert rig.states(first)[-1] == "completed"
    rig.run(2.0)
    rig.adverse()
    assert rig.states()[:2] == ["triggered", "requested"] and rig.events[-1].pair == "right"


def test_health_reports_episode_counts_by_outcome_and_the_current_state(rig):
    rig.perception.age_s = 2.0
    rig.adverse()
    rig.perception.age_s = 0.05
    rig.run(10.0)
    running_episode(rig)
    health = rig.core.health()
    assert health["episodes_refused"] == 1.0 and health["episodes_completed"] == 0.0
    assert health["left_state"] == 4.0 and health["right_state"] == 0.0 and health["episodes_open"] == 1.0
    assert health["perception_alive"] == health["arm_controller_alive"] == health["trial_active"] == 1.0
    rig.stop()
    health = rig.core.health()
    assert health["episodes_aborted"] == 1.0 and health["stop_active"] == 1.0 and health["left_state"] == 0.0


def test_arm_events_for_another_episode_are_ignored(rig):
    running_episode(rig)
    rig.probe.publish(
        keys.assist_episode("sim", "left"),
        AssistEvent(t_ns=rig.now(), episode_id="P99-t1r1-e4", pair="left", state="aborted", source="arm_controller"),
    )
    rig.run(0.0)
    assert rig.states() == RUNNING


def test_health_message_carries_the_episode_figures(rig):
    reports: list[Health] = []
    rig.probe.subscribe(keys.health("sim", "coordinator"), Health, lambda k, m: reports.append(m))
    running_episode(rig)
    rig.run(1.0)
    assert reports[-1].extra["left_state"] == 4.0 and reports[-1].extra["episodes_open"] == 1.0
    assert reports[-1].status == "ok"
    rig.arm.die()
    rig.run(1.0)
    assert reports[-1].extra["episodes_aborted"] == 1.0
    assert reports[-1].status == "degraded: arm_controller not alive"
