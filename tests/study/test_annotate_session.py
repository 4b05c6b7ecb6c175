"""The review's state: answers saved at once, a reopened review continues at the first unanswered flag, and
annotations.csv rows in the study format, merged with what the file already holds. `asa annotate` refuses bad
input with exit status 2."""

from __future__ import annotations

import pytest

from common import keys
from common.labels import AFFECT_STATES
from services.cli import main
from services.recorder.writer import RecordingWriter
from services.study.annotate.flags import Flag, Reason, Trial
from services.study.annotate.session import SessionError, open_review, write_annotations
from services.study.dataset import load_table
from services.study.tables import AnnotationRow, Annotations, DatasetError
from tests.study.test_annotate_flags import T0, S, estimate, task

TRIAL = Trial("P07", "C", 2, 1, T0, T0 + 60 * S, True)


def _flags() -> list[Flag]:
    return [
        Flag(TRIAL, T0 + round(t * S), (Reason("error", "dropped it", T0 + round(t * S)),)) for t in (4, 9.5, 20, 41.25)
    ]


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "session-000.mcap"
    path.write_bytes(b"stands in for a recording: the review knows it by name and size")
    return path


def _csv(path) -> list[str]:
    return path.read_text().splitlines()


def test_answers_are_saved_at_once_and_a_reopened_review_continues_at_the_first_unanswered(tmp_path, recording):
    out = tmp_path / "study"
    review = open_review(out, [recording], _flags)
    assert review.first_unanswered() == 0 and (out / "annotate-session-000.json").exists()
    review.answer(0, "focused")
    review.answer(2, "stressed")  # the participant skipped flag 1

    def no_new_flags() -> list[Flag]:
        raise AssertionError("a resumed review keeps its flags")

    again = open_review(out, [recording], no_new_flags)
    assert again.answers == {0: "focused", 2: "stressed"} and again.first_unanswered() == 1
    assert [f.t_s for f in again.flags] == [4.0, 9.5, 20.0, 41.25]
    assert again.flags[0].reasons == (Reason("error", "dropped it", T0 + 4 * S),)
    again.answer(1, "frustrated")
    again.answer(0, "happy")  # changed their mind
    assert open_review(out, [recording], no_new_flags).first_unanswered() == 3
    assert _csv(out / "annotations.csv") == [
        "participant,group,task,trial,t_s,state",
        "P07,C,2,1,4.0,happy", "P07,C,2,1,9.5,frustrated", "P07,C,2,1,20.0,stressed",
    ]  # fmt: skip


def test_restart_discards_the_saved_review(tmp_path, recording):
    review = open_review(tmp_path, [recording], _flags)
    review.answer(0, "sad")
    review.answer(3, "sad")
    fresh = open_review(tmp_path, [recording], lambda: _flags()[:2], restart=True)
    assert fresh.answers == {} and len(fresh.flags) == 2  # flag 3 is gone, and its row with it
    assert _csv(tmp_path / "annotations.csv") == ["participant,group,task,trial,t_s,state"]


def test_the_rows_load_as_the_study_datasets_annotations_and_other_rows_are_kept(tmp_path, recording):
    path = tmp_path / "annotations.csv"
    earlier = [AnnotationRow("P03", "A", 1, 1, 12.5, "neutral"), AnnotationRow("P07", "C", 2, 1, 9.5, "sad")]
    write_annotations(path, earlier)
    review = open_review(tmp_path, [recording], _flags)
    review.answer(1, "focused")  # the same moment as P07's earlier row: this review's answer replaces it
    table, _ = load_table(path, Annotations)
    assert list(table.rows()) == [
        AnnotationRow("P03", "A", 1, 1, 12.5, "neutral"), AnnotationRow("P07", "C", 2, 1, 9.5, "focused"),
    ]  # fmt: skip
    assert set(table.state) <= set(AFFECT_STATES)


def test_a_broken_annotations_csv_is_refused_not_overwritten(tmp_path, recording):
    path = tmp_path / "annotations.csv"
    path.write_text("participant,group,task,trial,t_s,state\nP01,C,1,1,2.0,Stressed\n")
    with pytest.raises(DatasetError, match="annotations.csv line 2: state 'Stressed'"):
        open_review(tmp_path, [recording], _flags)
    assert "Stressed" in path.read_text()


def test_a_bad_answer_is_refused_by_name(tmp_path, recording):
    review = open_review(tmp_path, [recording], _flags)
    with pytest.raises(SessionError, match="'angry' is not one of neutral"):
        review.answer(0, "angry")
    with pytest.raises(SessionError, match="flag 9 does not exist"):
        review.answer(9, "sad")
    assert review.answers == {}


def test_the_review_of_a_changed_recording_is_not_resumed(tmp_path, recording):
    open_review(tmp_path, [recording], _flags).answer(0, "sad")
    recording.write_bytes(b"a longer file than the one this review was made for")
    with pytest.raises(SessionError, match="--restart"):
        open_review(tmp_path, [recording], _flags)
    state = tmp_path / "annotate-session-000.json"
    state.write_text("{not json")
    with pytest.raises(SessionError, match="not a review state file"):
        open_review(tmp_path, [recording], _flags)


def test_the_review_of_a_recording_still_being_written_is_resumed_and_its_answers_restored(tmp_path, recording):
    out = tmp_path / "study"
    open_review(out, [recording], _flags).answer(0, "sad")
    with open(recording, "ab") as f:
        f.write(b" ... and the recorder wrote on")  # the live recorder, or the next file of a rotation
    (out / "annotations.csv").write_text("participant,group,task,trial,t_s,state\n")  # (emptied meanwhile)
    rotated = tmp_path / "session-001.mcap"
    rotated.write_bytes(b"the next file")
    again = open_review(out, [recording, rotated], _flags)
    assert again.answers == {0: "sad"}
    assert _csv(out / "annotations.csv")[1:] == ["P07,C,2,1,4.0,sad"]
    with open(recording, "r+b") as f:
        f.write(b"X")  # rewritten, not written on: another recording
    with pytest.raises(SessionError, match="--restart"):
        open_review(out, [recording, rotated], _flags)


def _recording(tmp_path, messages) -> str:
    writer = RecordingWriter(tmp_path / "rec", "r", {"participant": "P07", "group": "C"})
    for i, msg in enumerate(messages):
        writer.write(keys.task_events("s"), msg, log_time_ns=msg.t_ns + i)
    writer.close()
    return str(writer.paths[0])


def test_asa_annotate_refuses_a_missing_file_an_unreadable_one_and_one_without_trials(tmp_path, capsys):
    out = str(tmp_path / "study")
    assert main(["annotate", str(tmp_path / "nope.mcap"), "--out", out]) == 2
    assert "nope.mcap: no such recording" in capsys.readouterr().err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    assert main(["annotate", str(junk), "--out", out]) == 2
    assert "junk.mcap" in capsys.readouterr().err
    no_trials = _recording(tmp_path, [estimate(1.0, "neutral"), estimate(2.0, "adverse")])
    assert main(["annotate", no_trials, "--out", out]) == 2
    assert "no trials" in capsys.readouterr().err


def test_asa_annotate_list_prints_the_flags_and_saves_the_review(tmp_path, capsys):
    rec = _recording(
        tmp_path, [task(0.0, "start"), task(7.0, "error", detail="dropped test_tube_2"), task(30.0, "end")]
    )
    out = tmp_path / "study"
    assert main(["annotate", rec, "--out", str(out), "--list"]) == 0
    printed = capsys.readouterr().out
    assert "Something went wrong in the task (dropped test_tube_2)" in printed and "1 flagged moments" in printed
    assert (out / "annotate-r-000.json").exists()


def test_asa_annotate_task_reviews_only_that_tasks_moments(tmp_path, capsys):
    import msgspec

    first = [task(0.0, "start"), task(7.0, "error", detail="dropped test_tube_2"), task(30.0, "end")]
    second = [msgspec.structs.replace(m, task=3, t_ns=m.t_ns + 60 * S) for m in first]
    rec = _recording(tmp_path, [*first, *second])
    assert main(["annotate", rec, "--out", str(tmp_path / "all"), "--list"]) == 0
    assert "2 flagged moments" in capsys.readouterr().out
    assert main(["annotate", rec, "--out", str(tmp_path / "t3"), "--list", "--task", "3"]) == 0
    printed = capsys.readouterr().out
    assert "1 flagged moments" in printed and "task 3 trial 1" in printed and "task 2" not in printed
