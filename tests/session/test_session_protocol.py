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
