"""The protocol's steps and the session file that makes a session resumable."""

import pytest

from services.session.protocol import SessionError, SessionState, open_session, steps


def test_steps_follow_the_papers_protocol():
    assert steps([1, 2, 3], adapt=False) == [
        "consent", "baseline", "training_trial",
        "task:1", "annotate:1", "task:2", "annotate:2", "task:3", "annotate:3",
        "survey:1", "survey:2", "survey:3", "dataset",
    ]  # fmt: skip
    with_adapt = steps([1, 2, 3], adapt=True)
    assert with_adapt.index("adapt:1") == with_adapt.index("annotate:1") + 1
    assert "adapt:3" not in with_adapt  # nothing left to use a model adapted after the last task


def test_a_session_file_resumes_only_for_the_same_participant_and_group(tmp_path):
    path = tmp_path / "sessions" / "P01" / "session.json"
    state = open_session(path, "P01", "C", 1, [1, 2], 3)
    state.done.append("consent")
    state.outputs["consent"] = {"consent": True}
    state.save(path)
    again = open_session(path, "P01", "C", 1, [1, 2], 3)
    assert again.done == ["consent"] and again.outputs["consent"] == {"consent": True} and again.updated
    with pytest.raises(SessionError, match="belongs to participant P01 in group C"):
        open_session(path, "P01", "B", 1, [1, 2], 3)
    with pytest.raises(SessionError, match="group must be one of"):
        open_session(tmp_path / "x.json", "P02", "D", 1, [1], 1)


def test_a_damaged_session_file_is_refused_with_a_way_out(tmp_path):
    path = tmp_path / "session.json"
    path.write_text('{"participant": "P01"')
    with pytest.raises(SessionError, match="move it away"):
        SessionState.load(path)


def test_session_options_refuse_what_cannot_be_a_session(tmp_path):
    from services.session.runner import SessionOptions

    bad = {
        "participant": ("", "participant id must be"),
        "group": ("D", "group must be A, B or C"),
        "tasks": ([1, 4], "tasks must be distinct tasks out of 1, 2, 3"),
        "trials": (0, "trials per task must be at least 1"),
        "baseline_s": (float("nan"), "the baseline must be finite"),
    }
    good = dict(participant="P07", group="C", out=tmp_path)
    SessionOptions(**good)
    SessionOptions(**(good | {"participant": "lab-3_P07"}))
    for field, (value, message) in bad.items():
        with pytest.raises(ValueError, match=message):
            SessionOptions(**(good | {field: value}))
    with pytest.raises(ValueError, match="it names a directory"):
        SessionOptions(**(good | {"participant": "../P07"}))


def test_a_prompt_with_no_one_to_answer_stops_the_session_with_a_way_out(tmp_path):
    from services.session.runner import SessionOptions, SessionRunner

    def closed(_prompt: str) -> str:
        raise EOFError

    runner = SessionRunner(SessionOptions(participant="P07", group="C", out=tmp_path), None, say=lambda _m: None,
                           ask=closed)  # fmt: skip
    with pytest.raises(SessionError, match="give the answers with --answers FILE"):
        runner.run()  # the first step (consent) asks
