"""The review's flag rules on hand-made message sequences: each rule fires, holds and warm-up are respected,
duplicates are one reason, close candidates are one flag, flags are timed from their trial's start."""

from __future__ import annotations

import itertools

import pytest

from common.labels import AFFECT_CATEGORIES
from common.messages import (
    AffectEstimate,
    AssistEvent,
    ModalityAvailability,
    MotionFeatureVector,
    PhysioFeatureVector,
    TaskEvent,
)
from services.study.annotate import RecordingError, find_flags
from services.study.annotate.flags import FlagRules, flag_moments, trials_of
from services.study.annotate.recording import Recording

S = 1_000_000_000
T0 = 1_800_000_000 * S  # the trial's start
AVAIL = ModalityAvailability(face=True, physio=True, motion_left=True, motion_right=True)
NO_SPACING = FlagRules(min_spacing_s=0.0)


def at(t_s: float) -> int:
    return T0 + round(t_s * S)


def task(t_s: float, kind: str, trial: int = 1, **kw) -> TaskEvent:
    return TaskEvent(t_ns=at(t_s), participant="P07", group="C", task=2, trial=trial, kind=kind, **kw)


def estimate(t_s: float, category: str, operator: str = "P07") -> AffectEstimate:
    r = [0.8 if c == category else 0.1 for c in AFFECT_CATEGORIES]
    p = {"neutral": [0.7] + [0.05] * 6, "productive": [0.05, 0.7] + [0.05] * 5, "adverse": [0.05] * 5 + [0.7, 0.05]}
    return AffectEstimate(
        t_ns=at(t_s), operator=operator, p_states=p[category], r_categories=r, p_adverse=r[2], state="x",
        category=category, availability=AVAIL, available=True, model_id="m",
    )  # fmt: skip


def estimates(t0: float, t1: float, category: str, hz: float = 10.0) -> list[AffectEstimate]:
    n = round((t1 - t0) * hz)
    return [estimate(t0 + i / hz, category) for i in range(n)]


def physio(t_s: float, hr: float, ok: bool = True) -> PhysioFeatureVector:
    return PhysioFeatureVector(
        t_ns=at(t_s), side="left", names=["hr_mean_bpm", "rmssd_ms"], values=[hr, 40.0], mask=[ok, True]
    )


def motion(t_s: float, side: str, activity: float) -> MotionFeatureVector:
    return MotionFeatureVector(t_ns=at(t_s), side=side, names=["activity"], values=[activity], mask=[True])


def assist(t_s: float, state: str, episode: str = "P07-t2r1-e1", source: str = "coordinator") -> AssistEvent:
    return AssistEvent(
        t_ns=at(t_s), episode_id=episode, pair="left", state=state, source=source, object_name="test_tube_2"
    )


def trial(*inside, end_s: float = 60.0, trial_no: int = 1) -> list:
    """A trial from 0 to end_s around the given messages, in time order."""
    return sorted([task(0.0, "start", trial_no), *inside, task(end_s, "end", trial_no)], key=lambda m: m.t_ns)


def kinds(flags) -> list[list[str]]:
    return [[r.kind for r in f.reasons] for f in flags]


def test_a_category_change_that_holds_is_flagged_where_it_began():
    msgs = trial(*estimates(0, 10, "productive"), *estimates(10, 20, "adverse"))
    (flag,) = flag_moments(msgs, NO_SPACING)
    assert flag.t_s == 10.0 and flag.reasons[0].kind == "category_change"
    assert flag.reasons[0].detail == "productive → adverse"


def test_a_category_flicker_shorter_than_the_hold_is_not_a_change():
    msgs = trial(*estimates(0, 10, "productive"), *estimates(10, 10.5, "adverse"), *estimates(10.5, 20, "productive"))
    assert flag_moments(msgs, FlagRules(category_hold_s=1.0)) == []


def test_another_operators_estimates_do_not_flag_this_participant():
    other = [estimate(10 + i / 10, "adverse", operator="P08") for i in range(50)]
    msgs = trial(*estimates(0, 20, "productive"), *other)
    assert flag_moments(msgs, NO_SPACING) == []


def test_a_sharp_heart_rate_change_is_flagged_and_a_slow_drift_or_a_masked_value_is_not():
    jump = trial(*[physio(4 + i * 0.5, 70.0 if i < 10 else 84.0) for i in range(20)])
    (flag,) = flag_moments(jump, NO_SPACING)
    assert (flag.t_s, kinds([flag])) == (9.0, [["hr_change"]])
    assert flag.reasons[0].detail == "70 → 84 bpm"
    drift = trial(*[physio(4 + i * 0.5, 70.0 + 0.5 * i) for i in range(40)])  # 20 bpm over 20 s, 5 per 5 s window
    assert flag_moments(drift, NO_SPACING) == []
    masked = trial(*[physio(4 + i * 0.5, 70.0 if i < 10 else 140.0, ok=i < 10) for i in range(20)])
    assert flag_moments(masked, NO_SPACING) == []


def test_a_sharp_motion_change_is_flagged_per_forearm():
    msgs = trial(*[motion(4 + i * 0.2, "right", 0.1 if i < 20 else 0.8) for i in range(40)],
                 *[motion(4 + i * 0.2, "left", 0.1) for i in range(40)])  # fmt: skip
    (flag,) = flag_moments(msgs, NO_SPACING)
    assert flag.t_s == 8.0 and flag.reasons[0].kind == "motion_change" and "right forearm" in flag.reasons[0].detail


def test_feature_jumps_in_the_first_seconds_of_a_trial_are_warm_up():
    msgs = trial(*[physio(0.5 + i * 0.5, 0.0 if i < 2 else 75.0) for i in range(10)])  # the PPG settling at 1.5 s
    assert flag_moments(msgs, FlagRules(min_spacing_s=0.0, settle_s=3.0)) == []
    assert kinds(flag_moments(msgs, FlagRules(min_spacing_s=0.0, settle_s=0.0))) == [["hr_change"]]


def test_errors_and_assist_start_and_end_are_flagged_once_per_episode():
    msgs = trial(
        task(12.0, "error", detail="dropped test_tube_2"),
        assist(20.0, "triggered"), assist(21.0, "running", source="arm_controller"),
        assist(21.5, "running", source="arm_controller"),
        assist(30.0, "completed", source="arm_controller"), assist(30.0, "completed", source="coordinator"),
        assist(40.0, "refused", episode="P07-t2r1-e2"),  # never ran: nothing the participant saw start
    )  # fmt: skip
    flags = flag_moments(msgs, NO_SPACING)
    assert [(f.t_s, k) for f, k in zip(flags, kinds(flags), strict=True)] == [
        (12.0, ["error"]), (21.0, ["assist_start"]), (30.0, ["assist_end"]),
    ]  # fmt: skip
    assert flags[0].reasons[0].detail == "dropped test_tube_2"
    assert flags[2].reasons[0].detail == "left arm, test_tube_2, completed"


def test_candidates_closer_than_the_spacing_are_one_flag_with_the_reasons_by_priority():
    msgs = trial(
        *estimates(0, 10, "productive"), *estimates(10, 30, "adverse"),
        task(12.0, "error"), task(12.5, "error", detail="again"),  # two errors: the flag keeps the first
        assist(16.0, "running"),  # 6 s after the first: a flag of its own
    )  # fmt: skip
    flags = flag_moments(msgs, FlagRules(min_spacing_s=5.0))
    assert [f.t_s for f in flags] == [10.0, 16.0]
    assert kinds(flags) == [["error", "category_change"], ["assist_start"]]
    assert flags[0].reasons[0].t_ns == at(12.0)  # the error came 2 s after the moment the flag shows
    assert all(b.t_ns - a.t_ns >= 5 * S for a, b in itertools.pairwise(flags))


def test_flags_are_timed_from_their_trials_start_and_nothing_between_trials_is_flagged():
    first = trial(task(10.0, "error"), end_s=20.0)
    gap = [task(25.0, "error")]  # between trials
    second = [task(30.0, "start", 2), task(37.5, "error", 2), task(50.0, "stop", 2)]
    flags = flag_moments([*first, *gap, *second], NO_SPACING)
    assert [(f.trial.trial, f.t_s) for f in flags] == [(1, 10.0), (2, 7.5)]


def test_a_trial_without_an_end_runs_to_the_last_message():
    msgs = [task(0.0, "start"), task(5.0, "error"), estimate(9.0, "neutral")]
    (t,) = trials_of(msgs)
    assert (t.finished, t.t1_ns) == (False, at(9.0))
    assert [f.t_s for f in flag_moments(msgs, NO_SPACING)] == [5.0]


def test_a_recording_without_trials_is_refused_by_name():
    rec = Recording(paths=(), messages=[estimate(1.0, "neutral")], metadata={})
    with pytest.raises(RecordingError, match="no trials"):
        find_flags(rec, FlagRules())


def test_participant_and_group_missing_from_the_task_events_come_from_the_recordings_metadata():
    msgs = [
        TaskEvent(t_ns=at(t), participant="", group="", task=1, trial=1, kind=k)
        for t, k in ((0, "start"), (5, "error"))
    ]
    (flag,) = find_flags(Recording((), msgs, {"participant": "P09", "group": "B"}), NO_SPACING)
    assert (flag.trial.participant, flag.trial.group) == ("P09", "B")
    with pytest.raises(RecordingError, match="group"):
        find_flags(Recording((), msgs, {"participant": "P09"}), NO_SPACING)


def test_bad_rules_are_refused():
    with pytest.raises(ValueError, match="min_spacing_s"):
        FlagRules(min_spacing_s=-1.0)


def test_candidates_at_one_time_are_one_moment_even_with_no_spacing():
    msgs = [task(0.0, "start"), task(10.0, "error", detail="dropped it"), *estimates(5.0, 10.0, "neutral"),
            *estimates(10.0, 20.0, "adverse"), task(30.0, "end")]  # fmt: skip
    flags = flag_moments(msgs, NO_SPACING)
    times = [f.t_ns for f in flags]
    assert len(times) == len(set(times))
