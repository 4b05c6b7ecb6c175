"""`asa session run` end to end on the simulator with scripted answers: killed after the baseline, resumed,
and the study dataset written."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from services.session.survey import QUESTIONNAIRE
from services.study.dataset import load_dataset

REPO = Path(__file__).resolve().parents[2]


def _cmd(out: Path, answers: Path) -> list[str]:
    args = ["--participant", "P04", "--group", "C", "--out", str(out), "--tasks", "1", "--trials", "1"]
    return [
        sys.executable,
        "-m",
        "services.cli",
        "session",
        "run",
        *args,
        "--baseline-s",
        "15",
        "--answers",
        str(answers),
    ]


def _done(out: Path) -> list[str]:
    path = out / "sessions" / "P04" / "session.json"
    try:
        return json.loads(path.read_text())["done"]
    except (OSError, ValueError):
        return []


def test_session_resumes_after_a_kill_and_writes_the_dataset(tmp_path):
    answers = tmp_path / "answers.json"
    scripted = {i.name: 3 + n for n, i in enumerate(QUESTIONNAIRE)}
    answers.write_text(json.dumps({"consent": True, "surveys": {"1": scripted}}))
    out = tmp_path / "study"
    first = subprocess.Popen(_cmd(out, answers), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while "baseline" not in _done(out) and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert "baseline" in _done(out), first.communicate()[0] if first.poll() is not None else "baseline never done"
    os.killpg(first.pid, signal.SIGKILL)  # mid-way through the training trial
    first.wait()
    assert "dataset" not in _done(out)

    second = subprocess.run(_cmd(out, answers), cwd=REPO, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stdout + second.stderr
    assert "resuming P04: 2 of 7 steps done" in second.stdout
    assert "ok   polar:left" not in second.stdout  # the checks and the baseline are not repeated
    state = json.loads((out / "sessions" / "P04" / "session.json").read_text())
    assert (
        state["done"]
        == ["consent", "baseline", "training_trial", "task:1", "annotate:1", "survey:1", "dataset"][
            : len(state["done"])
        ]
        and state["done"][-1] == "dataset"
    )
    assert state["consent"] is True and state["outputs"]["baseline"]["baseline"]["resting_hr_bpm"] > 40

    ds = load_dataset(out)
    assert ds.participants.participant.tolist() == ["P04"] and ds.participants.group.tolist() == ["C"]
    assert ds.trials.task.tolist() == [1] and len(ds.annotations) > 3 and len(ds.predictions) > 100
    assert dict(zip(ds.surveys.item.tolist(), ds.surveys.score.tolist(), strict=True)) == scripted
    assert (out / "sessions" / "P04" / "baseline.json").exists() and (out / "windows.npz").exists()
