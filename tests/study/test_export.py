"""`asa export-study`: trials, annotations and predictions from a recording's messages."""

from __future__ import annotations

import subprocess
import sys

from common import keys
from common.messages import AffectEstimate, ModalityAvailability, SelfAnnotation, TaskEvent
from services.recorder.writer import RecordingWriter
from services.study.dataset import load_dataset
from services.study.export import collect

T0 = 1_800_000_000_000_000_000
AVAIL = ModalityAvailability(face=True, physio=True, motion_left=True, motion_right=True)


def _ev(t: float, kind: str, **kw) -> TaskEvent:
    return TaskEvent(t_ns=T0 + int(t * 1e9), participant="P01", group="C", task=2, trial=1, kind=kind, **kw)


def _est(t: float, k: int) -> AffectEstimate:
    p = [0.9 if i == k else 0.1 / 6 for i in range(7)]
    return AffectEstimate(
        t_ns=T0 + int(t * 1e9), operator="P01", p_states=p, r_categories=[1 / 3] * 3, p_adverse=0.1, state="x",
        category="x", availability=AVAIL, available=True, model_id="m",
    )  # fmt: skip


def _messages():
    ev, est = _ev, _est
    return [
        est(-1.0, 0),  # before the trial: not a prediction of it
        ev(0.0, "start"),
        est(1.0, 1),
        SelfAnnotation(t_ns=T0, participant="P01", group="C", task=2, trial=1, t_s=1.2, state="focused"),
        est(2.0, 4),
        ev(2.5, "progress", progress=0.5),
        ev(4.0, "end", progress=0.5, success=False),
        est(5.0, 0),  # after it
    ]


def test_trials_annotations_and_predictions_come_out_of_the_messages():
    ds = collect(_messages()).dataset()
    assert [(t.task, t.trial, t.duration_s, t.completion) for t in ds.trials.rows()] == [(2, 1, 4.0, 0.5)]
    assert [(a.t_s, a.state) for a in ds.annotations.rows()] == [(1.2, "focused")]
    assert [round(p.t_s, 3) for p in ds.predictions.rows()] == [1.0, 2.0]


def test_export_study_writes_the_layout_from_a_recording(tmp_path):
    ds = load_dataset(_export(tmp_path, _messages(), "rec"))
    assert len(ds.predictions.t_s) == 2 and len(ds.annotations.t_s) == 1 and list(ds.participants.group) == ["C"]


def _export(tmp_path, messages, name: str):
    writer = RecordingWriter(tmp_path / name, name, {})
    for i, msg in enumerate(messages):
        writer.write(keys.task_events("s"), msg, log_time_ns=T0 + i)
    writer.close()
    out = tmp_path / "study"
    argv = [sys.executable, "-m", "services.cli", "export-study", str(writer.paths[0]), "--out", str(out)]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return out


def test_export_keeps_what_the_recordings_do_not_hold_annotations_surveys_and_other_participants(tmp_path):
    out = tmp_path / "study"
    out.mkdir()
    # asa annotate's answers and a session's surveys for P01, which no recording carries
    (out / "annotations.csv").write_text("participant,group,task,trial,t_s,state\nP01,C,2,1,3.5,stressed\n")
    (out / "surveys.csv").write_text("participant,group,task,item,score\nP01,C,2,trust,7\n")
    without_self_reports = [m for m in _messages() if not isinstance(m, SelfAnnotation)]
    _export(tmp_path, without_self_reports, "p01")
    ds = load_dataset(out)
    assert [(a.participant, a.t_s, a.state) for a in ds.annotations.rows()] == [("P01", 3.5, "stressed")]
    assert [(s.participant, s.item, s.score) for s in ds.surveys.rows()] == [("P01", "trust", 7.0)]
    # another participant's recording, exported into the same study: P01's rows stay
    other = [_ev2(m) for m in _messages()]
    _export(tmp_path, other, "p02")
    ds = load_dataset(out)
    assert sorted(ds.participants.participant.tolist()) == ["P01", "P02"]
    assert sorted(set(ds.trials.participant.tolist())) == ["P01", "P02"]
    assert [(a.participant, a.t_s) for a in ds.annotations.rows()] == [("P01", 3.5), ("P02", 1.2)]
    assert len(ds.predictions) == 4


def _ev2(msg):
    """The message as participant P02 (group A) would have sent it."""
    import msgspec

    if isinstance(msg, TaskEvent | SelfAnnotation):
        return msgspec.structs.replace(msg, participant="P02", group="A")
    return msgspec.structs.replace(msg, operator="P02")
