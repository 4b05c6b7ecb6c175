"""`asa eval --recording`: the participant's own answers (`--annotations`) are what it scores against."""

from __future__ import annotations

import subprocess
import sys

from common import keys
from common.messages import SelfAnnotation
from services.recorder.writer import RecordingWriter
from tests.study.test_export import _messages


def _recording(tmp_path):
    writer = RecordingWriter(tmp_path / "rec", "r", {"participant": "P01"})
    for i, msg in enumerate(m for m in _messages() if not isinstance(m, SelfAnnotation)):  # as a lab records it
        writer.write(keys.task_events("s"), msg, log_time_ns=msg.t_ns + i)
    writer.close()
    return writer.paths[0]


def _eval(*args: str) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-m", "services.cli", "eval", *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=120)


def test_eval_scores_against_the_answers_asa_annotate_wrote(tmp_path):
    rec = _recording(tmp_path)
    result = _eval("--recording", str(rec))
    assert result.returncode == 2 and "--annotations" in result.stderr  # said at once, before any rerun
    answers = tmp_path / "annotations.csv"
    answers.write_text("participant,group,task,trial,t_s,state\nP01,C,2,1,1.2,focused\nP01,C,2,1,2.1,frustrated\n")
    result = _eval("--recording", str(rec), "--annotations", str(answers), "--out", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr
    assert "recorded: accuracy 1.000" in result.stdout  # the recorded estimates at 1 s (focused), 2 s (frustrated)
    assert (tmp_path / "out" / "estimation.json").exists()


def test_a_missing_model_is_one_line_not_a_traceback(tmp_path):
    answers = tmp_path / "annotations.csv"
    answers.write_text("participant,group,task,trial,t_s,state\nP01,C,2,1,1.2,focused\n")
    result = _eval("--recording", str(_recording(tmp_path)), "--annotations", str(answers), "--model", "/no.onnx")
    assert result.returncode == 2 and "Traceback" not in result.stderr and "/no.onnx" in result.stderr
