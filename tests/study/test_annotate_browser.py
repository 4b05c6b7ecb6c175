"""`asa annotate` end to end on a recorded batch-sim session: the flags of a real recording, and the review page
in a real headless Chromium driven by the keyboard — the face clip plays, keys 1–7 answer, skip and back move,
a stopped and restarted `asa annotate` continues at the first unanswered moment, Finish ends the command."""

from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from common.bus import InProcNetwork
from services.study.annotate import FlagRules, find_flags
from services.study.annotate.recording import open_recording
from services.study.dataset import load_table
from services.study.tables import Annotations
from sim.stack import start_stack
from tests.dashboard import test_browser as dashboard

CHROMIUM = dashboard.CHROMIUM
browser = dashboard.browser  # the dashboard test's fixture: a fresh headless Chromium per test

needs_browser = pytest.mark.skipif(
    not os.access(CHROMIUM, os.X_OK) or importlib.util.find_spec("playwright") is None,
    reason=f"needs {CHROMIUM} (apt-get install chromium) and playwright (pip install playwright)",
)
SIM = ["camera_hz=2.0", "face_hz=5.0", "tasks=[1]", "trials_per_task=1", "group='C'",
       "scripted_states=[{from_s = 6.0, to_s = 30.0, state = 'stressed'}]"]  # fmt: skip
# the review reads the face camera, features, estimates, task and assist events: the rest is left out (smaller, faster)
NOT_RECORDED = "exclude=['sim/**', 'arm/**', 'perception/**', 'raw/imu/**', 'raw/ppg/**', 'health/**']"
SPACING = "2"


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """28 s of a simulated group-C session (an adverse spell from 6 s: an assist by about 23 s), recorded."""
    directory = tmp_path_factory.mktemp("rec")
    net = InProcNetwork("ann")
    recorder = [f"directory={str(directory)!r}", "name='session'", NOT_RECORDED]
    stack = start_stack(net, overrides={"sim": SIM, "recorder": recorder}, with_recorder=True)
    try:
        net.run_for(28.0)
    finally:
        stack.close()
    (path,) = sorted(directory.glob("session-*.mcap"))
    return path


def test_a_recorded_session_is_flagged_at_its_assist_episode_and_the_estimators_category_change(recording):
    flags = find_flags(open_recording([recording]), FlagRules(min_spacing_s=float(SPACING)))
    reasons = {r.kind for f in flags for r in f.reasons}
    assert {"assist_start", "assist_end", "category_change"} <= reasons, [f.reasons for f in flags]
    assert all(f.trial.participant == "p01" and f.trial.group == "C" and f.trial.task == 1 for f in flags)
    assert all(0 <= f.t_s <= 28.0 for f in flags) and [f.t_s for f in flags] == sorted(f.t_s for f in flags)


class Annotate:
    """`asa annotate` as the participant's machine runs it, in a subprocess."""

    def __init__(self, recording: Path, out: Path, *, sigint_ignored: bool = False):
        argv = [sys.executable, "-m", "services.cli", "annotate", str(recording), "--out", str(out),
                "--no-browser", "--min-spacing", SPACING]  # fmt: skip
        ignore = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=ignore)
        line = self.proc.stdout.readline()
        found = re.search(r"open (http://127\.0\.0\.1:\d+/)", line)
        assert found, f"no address in {line!r}; stderr: {self.proc.stderr.read() if self.proc.poll() else ''}"
        self.url = found[1]
        self.first_line = line

    def wait(self) -> tuple[int, str]:
        out, _ = self.proc.communicate(timeout=20)
        return self.proc.returncode, out


@pytest.fixture
def cleanup() -> Iterator[list[Annotate]]:
    started: list[Annotate] = []
    yield started
    for a in started:
        if a.proc.poll() is None:
            a.proc.kill()
            a.proc.wait()


def _open(context, url: str):
    page = context.new_page()
    page.goto(url)
    page.wait_for_function("window.annotate && window.annotate.ready", timeout=10_000)
    return page


def _rows(out: Path) -> list[tuple[float, str]]:
    table, _ = load_table(out / Annotations.FILE, Annotations)
    return [(r.t_s, r.state) for r in table.rows()]


def test_ctrl_c_stops_a_review_started_with_sigint_ignored(recording, tmp_path, cleanup):
    """A parent that ignores SIGINT (a test runner, a shell's background job) passes that on across exec; the
    review still stops on Ctrl-C and says how many moments were answered."""
    review = Annotate(recording, tmp_path / "study", sigint_ignored=True)
    cleanup.append(review)
    review.proc.send_signal(signal.SIGINT)
    code, out = review.wait()
    assert code == 0 and "of" in out and "answered" in out


@needs_browser
def test_the_participant_reviews_by_keyboard_resumes_after_a_restart_and_finishes(
    recording,
    browser,
    tmp_path,
    cleanup,
):
    out = tmp_path / "study"
    first = Annotate(recording, out)
    cleanup.append(first)
    page = _open(browser, first.url)
    n = page.evaluate("window.annotate.review.flags.length")
    assert n >= 3, "the test needs three flagged moments"
    assert page.inner_text("#progress-text").startswith(f"Moment 1 of {n}")
    assert page.locator("#reasons li").count() >= 1 and "into task 1, trial 1" in page.inner_text("#when")
    labels = page.locator("#states button").all_inner_texts()
    assert [t.split()[:2] for t in labels][:2] == [["1", "Neutral"], ["2", "Focused"]] and len(labels) == 7
    # the face clip plays: several frames of the recording's face camera shown in turn
    page.wait_for_function("window.annotate.framesShown >= 3", timeout=10_000)
    assert page.evaluate("document.getElementById('face').naturalWidth") > 0  # a decoded JPEG, not a broken image
    painted = page.evaluate(
        """() => { const c = document.getElementById('chart');
                   const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                   let k = 0; for (let i = 3; i < d.length; i += 4) k += d[i] > 0; return k; }"""
    )
    assert painted > 500, "the signal chart is blank"
    page.screenshot(path=str(tmp_path / "review.png"))
    flags = page.evaluate("window.annotate.review.flags")

    page.keyboard.press("6")  # stressed
    page.wait_for_function("window.annotate.index === 1", timeout=5_000)
    assert _rows(out) == [(flags[0]["t_s"], "stressed")]
    page.keyboard.press("ArrowRight")  # skip moment 2
    page.wait_for_function("window.annotate.index === 2", timeout=5_000)
    page.keyboard.press("2")  # focused, for moment 3
    page.wait_for_function("window.annotate.index !== 2", timeout=5_000)
    assert _rows(out) == [(flags[0]["t_s"], "stressed"), (flags[2]["t_s"], "focused")]

    first.proc.send_signal(signal.SIGINT)  # the experimenter stops it (or the machine goes down): answers are saved
    assert first.wait()[0] == 0
    page.close()

    second = Annotate(recording, out)
    cleanup.append(second)
    assert "2 answered, continuing at moment 2" in second.first_line
    page = _open(browser, second.url)
    assert page.evaluate("window.annotate.index") == 1  # the skipped moment
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("window.annotate.index === 0", timeout=5_000)
    assert page.get_attribute("#states button.chosen", "data-state") == "stressed"
    page.keyboard.press("ArrowRight")
    page.wait_for_function("window.annotate.index === 1", timeout=5_000)
    page.keyboard.press("4")  # fatigued; then on to the next unanswered moment, past the answered third
    for index in range(3, n):  # the rest: neutral
        page.wait_for_function(f"window.annotate.index === {index}", timeout=5_000)
        page.keyboard.press("1")
    page.wait_for_function("window.annotate.view === 'done'", timeout=5_000)
    assert f"all {n} moments" in page.inner_text("#done-text")
    page.click("#finish")
    page.wait_for_selector("#closed", state="visible", timeout=5_000)
    code, printed = second.wait()
    assert code == 0 and f"{n} of {n} answered" in printed
    rows = _rows(out)
    assert [t for t, _ in rows] == [f["t_s"] for f in flags]
    assert rows[0][1] == "stressed" and rows[1][1] == "fatigued" and rows[2][1] == "focused"
